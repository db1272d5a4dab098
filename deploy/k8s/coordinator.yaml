# The coordinator: one replica (it owns the job), its output folder on a
# persistent volume (frames, journal, snapshots: a restarted pod resumes).
apiVersion: v1
kind: Secret
metadata:
  name: sweep-token
type: Opaque
stringData:
  # A placeholder the coordinator refuses on 0.0.0.0 (it names it in its error):
  # kubectl create secret generic sweep-token --from-literal=token=$(openssl rand -hex 16) \
  #   --from-literal=operator=$(openssl rand -hex 16)
  token: change-me
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: sweep-out
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: sweep-coordinator
  labels: {app: sweep, role: coordinator}
spec:
  replicas: 1
  strategy: {type: Recreate}   # never two coordinators on one output folder
  selector:
    matchLabels: {app: sweep, role: coordinator}
  template:
    metadata:
      labels: {app: sweep, role: coordinator}
    spec:
      # serve exits 0 when every frame is final; do not restart it then.
      restartPolicy: Always
      terminationGracePeriodSeconds: 30
      containers:
        - name: coordinator
          image: sweep:local
          imagePullPolicy: IfNotPresent
          args:
            - coordinator
            - serve
            - /scenes/cornell-caustics/cornell-caustics.gltf
            - --out
            - /out
            - --listen
            - 0.0.0.0:7878
            - --heartbeat-ms
            - "2000"
            - --lease-ms
            - "10000"
          env:
            - name: SWEEP_TOKEN
              valueFrom: {secretKeyRef: {name: sweep-token, key: token}}
            # For `coordinator status --action hold|release|cancel` (optional key).
            - name: SWEEP_OPERATOR_TOKEN
              valueFrom: {secretKeyRef: {name: sweep-token, key: operator, optional: true}}
          ports:
            - {name: grpc, containerPort: 7878}
          # Margin for a slow start before liveness applies (the service
          # answers during PMC-ER's preprocess, which can take minutes).
          startupProbe:
            grpc: {port: 7878}
            periodSeconds: 10
            failureThreshold: 90
          readinessProbe:
            grpc: {port: 7878}   # grpc.health.v1 (needs no token)
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 7878}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 2Gi}
          volumeMounts:
            - {name: out, mountPath: /out}
      volumes:
        - name: out
          persistentVolumeClaim: {claimName: sweep-out}
---
apiVersion: v1
kind: Service
metadata:
  name: sweep-coordinator
spec:
  selector: {app: sweep, role: coordinator}
  ports:
    - {name: grpc, port: 7878, targetPort: grpc}
