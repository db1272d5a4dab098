//! Accepted connections, bounded and with deadlines (docs/distributed.md,
//! "Limits"). tonic applies `tcp_nodelay` and TCP keepalive only to
//! listeners it binds itself; with `serve_with_incoming_shutdown` the
//! accepted sockets are ours, so they are set here (without TCP_NODELAY a
//! unary call waits on Nagle + delayed ACK: ~40 ms per Register).
//!
//! - At most `max` connections are open; the next is accepted when one
//!   closes (until then it waits in the kernel's listen backlog), so idle
//!   sockets can never exhaust the process's file descriptors.
//! - A connection must send its first bytes within `handshake`, and is
//!   closed after `idle` without a byte from the peer. Live HTTP/2 peers
//!   answer keepalive pings every 30 s, so only dead or idle ones get there.

use std::io;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::{Instant, Sleep};
use tonic::transport::server::{Connected, TcpConnectInfo};

#[derive(Clone, Copy, Debug)]
pub struct ConnLimits {
    pub max: usize,
    pub handshake: Duration,
    pub idle: Duration,
}

/// One accepted connection: the socket, its slot, its deadline.
pub struct Conn {
    inner: TcpStream,
    _slot: OwnedSemaphorePermit,
    deadline: Pin<Box<Sleep>>,
    idle: Duration,
}

impl Connected for Conn {
    type ConnectInfo = TcpConnectInfo;
    fn connect_info(&self) -> TcpConnectInfo {
        self.inner.connect_info()
    }
}

impl AsyncRead for Conn {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<io::Result<()>> {
        let before = buf.filled().len();
        match Pin::new(&mut self.inner).poll_read(cx, buf) {
            Poll::Ready(Ok(())) => {
                if buf.filled().len() > before {
                    let next = Instant::now() + self.idle;
                    self.deadline.as_mut().reset(next);
                }
                Poll::Ready(Ok(()))
            }
            Poll::Pending => {
                // Nothing from the peer: past the deadline the connection goes.
                if self.deadline.as_mut().poll(cx).is_ready() {
                    return Poll::Ready(Err(io::Error::new(
                        io::ErrorKind::TimedOut,
                        "connection idle past its deadline",
                    )));
                }
                Poll::Pending
            }
            other => other,
        }
    }
}

impl AsyncWrite for Conn {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write(cx, buf)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.inner).poll_write_vectored(cx, bufs)
    }
    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }
}

/// Socket options tonic would set on a listener of its own.
fn tune(s: &TcpStream) {
    let _ = s.set_nodelay(true);
    let ka = socket2::TcpKeepalive::new().with_time(Duration::from_secs(30)).with_interval(Duration::from_secs(10));
    let _ = socket2::SockRef::from(s).set_tcp_keepalive(&ka);
}

/// The accepted connections of `listener`, under `limits`, as the stream
/// `serve_with_incoming_shutdown` takes. Also returns the slots, so that a
/// caller (a test, the status) can see how many are in use.
pub fn incoming(
    listener: TcpListener,
    limits: ConnLimits,
) -> (tokio_stream::wrappers::ReceiverStream<io::Result<Conn>>, Arc<Semaphore>) {
    let slots = Arc::new(Semaphore::new(limits.max.max(1)));
    let (tx, rx) = tokio::sync::mpsc::channel(16);
    let s = slots.clone();
    tokio::spawn(async move {
        loop {
            // A slot first: at the limit, new connections wait in the backlog.
            let Ok(slot) = s.clone().acquire_owned().await else { return };
            let (stream, _) = tokio::select! {
                r = listener.accept() => match r {
                    Ok(c) => c,
                    Err(e) => {
                        // EMFILE and friends: back off briefly instead of spinning.
                        tracing::warn!("accept: {e}");
                        drop(slot);
                        tokio::time::sleep(Duration::from_millis(50)).await;
                        continue;
                    }
                },
                _ = tx.closed() => return,
            };
            tune(&stream);
            let deadline = Box::pin(tokio::time::sleep(limits.handshake));
            let c = Conn { inner: stream, _slot: slot, deadline, idle: limits.idle };
            if tx.send(Ok(c)).await.is_err() {
                return;
            }
        }
    });
    (tokio_stream::wrappers::ReceiverStream::new(rx), slots)
}
