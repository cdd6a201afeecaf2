# The merge after config/batch/trial-job.yaml (issue 27): one pod gathers
# every shard-K-of-8 in /results/steep-100k into the files an unsharded
# trial writes (it refuses, naming them, if shards are missing).
apiVersion: batch/v1
kind: Job
metadata:
  name: chair-trial-steep-merge
  labels:
    app.kubernetes.io/name: chair-trial
spec:
  backoffLimit: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: chair-trial
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: merge
          image: chair-batch:0.1.0
          args: ["trial", "merge", "/results/steep-100k"]
          resources:
            requests:
              cpu: "1"
              memory: 128Mi
            limits:
              cpu: "1"
              memory: 128Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: chair-results
