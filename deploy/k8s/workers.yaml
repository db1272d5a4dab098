# Workers: a plain Deployment (pull workers need no index); scale with
# `kubectl scale deploy/sweep-worker --replicas=N` or an HPA. They fetch the
# scene from the coordinator by digest: no shared volume.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sweep-worker
  labels: {app: sweep, role: worker}
spec:
  replicas: 4
  selector:
    matchLabels: {app: sweep, role: worker}
  template:
    metadata:
      labels: {app: sweep, role: worker}
    spec:
      # SIGTERM: the worker finishes and submits its current task, then leaves.
      terminationGracePeriodSeconds: 120
      containers:
        - name: worker
          image: sweep:local
          imagePullPolicy: IfNotPresent
          args: ["worker", "join", "--host", "http://sweep-coordinator:7878"]
          env:
            - name: SWEEP_TOKEN
              valueFrom: {secretKeyRef: {name: sweep-token, key: token}}
          resources:
            requests: {cpu: "4", memory: 4Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: cache, mountPath: /var/cache/sweep}
      volumes:
        - name: cache
          emptyDir: {}
