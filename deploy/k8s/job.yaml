# wdd ingest of one collection as a Kubernetes Indexed Job: one pod per shard, all pods
# sharing one object-store cache. Kubernetes sets JOB_COMPLETION_INDEX in each pod; wdd takes
# it as the shard index, and --shards (below) must equal `completions`.
#
#   kubectl create secret generic wdd-s3 \
#     --from-literal=AWS_ACCESS_KEY_ID=... --from-literal=AWS_SECRET_ACCESS_KEY=...
#   head -c 32 /dev/urandom | base64 > cache.secret     # the cache secret (docs/cluster.md,
#   kubectl create secret generic wdd-cache-secret \    #   "Who may write": writers and
#     --from-file=cache.secret=cache.secret && shred -u cache.secret   # trusting readers only)
#   kubectl apply -f deploy/k8s/job.yaml
#   kubectl wait --for=condition=complete job/wdd-nightly --timeout=12h
#   kubectl apply -f deploy/k8s/collect.yaml     # merge: curves.jsonl + matrix
apiVersion: batch/v1
kind: Job
metadata:
  name: wdd-nightly
spec:
  completionMode: Indexed
  completions: 8                # number of shards: keep equal to --shards below
  parallelism: 8                # pods at once (any number up to completions)
  backoffLimitPerIndex: 3       # a failed shard is retried on its own (Kubernetes >= 1.29)
  maxFailedIndexes: 8
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: wdd
          image: REGISTRY/wdd:VERSION   # built from deploy/Dockerfile
          args:
            - ingest
            - /data/meshes
            - --run
            - $(WDD_RUN)
            - --shards
            - "8"
            - --cache
            - $(WDD_CACHE)
            - --local-cache
            - /scratch/wdd
            - --config
            - /etc/wdd/pipeline.toml
          env:
            - name: WDD_RUN
              value: nightly-2026-12-12     # one name per run; reruns reuse it
            - name: WDD_CACHE
              value: s3://my-bucket/wdd
            - name: WDD_CACHE_SECRET_FILE     # entries and run objects carry a MAC under it
              value: /etc/wdd-secret/cache.secret
            - name: AWS_REGION
              value: eu-west-1
            # - name: AWS_ENDPOINT          # S3-compatible stores (MinIO, Ceph, R2, ...)
            #   value: https://minio.example.org
            - name: AWS_ACCESS_KEY_ID
              valueFrom: { secretKeyRef: { name: wdd-s3, key: AWS_ACCESS_KEY_ID } }
            - name: AWS_SECRET_ACCESS_KEY
              valueFrom: { secretKeyRef: { name: wdd-s3, key: AWS_SECRET_ACCESS_KEY } }
          resources:
            requests: { cpu: "2", memory: 4Gi }
            limits: { memory: 8Gi }     # wdd reads the cgroup limit as its memory budget
          volumeMounts:
            - { name: meshes, mountPath: /data/meshes, readOnly: true }
            - { name: scratch, mountPath: /scratch }
            - { name: cache-secret, mountPath: /etc/wdd-secret, readOnly: true }
      volumes:
        - name: cache-secret            # a file readable by the pod's user only (0400)
          secret: { secretName: wdd-cache-secret, defaultMode: 0400 }
        - name: meshes
          persistentVolumeClaim: { claimName: mesh-collection, readOnly: true }
        - name: scratch
          emptyDir: {}
