# After the shards: one pod merges their records (and exits non-zero, naming them, if any
# mesh is missing or failed). Results go to the `results` volume.
apiVersion: batch/v1
kind: Job
metadata:
  name: wdd-nightly-collect
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: collect
          image: REGISTRY/wdd:VERSION
          args:
            - collect
            - $(WDD_RUN)
            - --cache
            - $(WDD_CACHE)
            - --local-cache
            - /scratch/wdd
            - --out
            - /results/curves.jsonl
            - --summary
            - /results/collect.json
          env:
            - name: WDD_RUN
              value: nightly-2026-12-12
            - name: WDD_CACHE
              value: s3://my-bucket/wdd
            - name: WDD_CACHE_SECRET_FILE     # checks the shards' records were written by jobs
              value: /etc/wdd-secret/cache.secret   # holding the secret
            - name: AWS_REGION
              value: eu-west-1
            - name: AWS_ACCESS_KEY_ID
              valueFrom: { secretKeyRef: { name: wdd-s3, key: AWS_ACCESS_KEY_ID } }
            - name: AWS_SECRET_ACCESS_KEY
              valueFrom: { secretKeyRef: { name: wdd-s3, key: AWS_SECRET_ACCESS_KEY } }
          volumeMounts:
            - { name: results, mountPath: /results }
            - { name: scratch, mountPath: /scratch }
            - { name: cache-secret, mountPath: /etc/wdd-secret, readOnly: true }
      volumes:
        - name: cache-secret
          secret: { secretName: wdd-cache-secret, defaultMode: 0400 }
        - name: results
          persistentVolumeClaim: { claimName: wdd-results }
        - name: scratch
          emptyDir: {}
