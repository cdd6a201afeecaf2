# The steep trial over 100 000 people as a Kubernetes Indexed Job (issue 27):
# 8 pods, pod K runs shard K of 8 (Kubernetes sets JOB_COMPLETION_INDEX; the
# entrypoint chair-shard adds `--shard $CHAIR_SHARDS`), all writing into one
# ReadWriteMany volume. When the Job is complete, trial-merge-job.yaml
# gathers the shards into trial.csv, trial.parquet, trial.json, trial.png:
#   kubectl apply -f config/batch/trial-job.yaml
#   kubectl wait --for=condition=complete --timeout=4h job/chair-trial-steep
#   kubectl apply -f config/batch/trial-merge-job.yaml
# The image: config/batch/Containerfile (push it where the cluster pulls
# from and write its name below). A fleet's replay is the same Job with
# args ["replay", "/results/fleet", "--out", "/results/fleet-replay"] and
# `chair replay merge` after it. Keep CHAIR_SHARDS equal to completions.
apiVersion: batch/v1
kind: Job
metadata:
  name: chair-trial-steep
  labels:
    app.kubernetes.io/name: chair-trial
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  # A pod that fails is retried alone (its shard's files are replaced whole);
  # one index failing twice fails the Job instead of merging a partial trial.
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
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
        - name: shard
          image: chair-batch:0.1.0
          command: ["/usr/local/bin/chair-shard"]
          args:
            - trial
            - /usr/share/chair/config/trials/steep.toml
            - --runs
            - "100000"
            - --out
            - /results/steep-100k
          env:
            - name: CHAIR_SHARDS
              value: "8"
            # The shard's threads: its CPU limit, not the node's cores.
            - name: RAYON_NUM_THREADS
              valueFrom:
                resourceFieldRef:
                  resource: limits.cpu
                  divisor: "1"
          resources:
            requests:
              cpu: "4"
              memory: 256Mi
            limits:
              cpu: "4"
              memory: 256Mi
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
