# visemed on Kubernetes, with the settings of haproxy.cfg and run.sh:
# daemons in a StatefulSet behind a headless Service, HAProxy in front of them
# hashing the path /v1/sessions/{id} (a Kubernetes Service alone balances by
# connection or client IP, not by session id: a session's producer and
# watchers would land on different daemons).  docs/OPERATIONS.md, "Many
# daemons behind a balancer".
#
#   kubectl create secret generic visemed-tokens --from-file=tokens.json
#   kubectl apply -f kubernetes.yaml
#
# The image is yours to build (visemed installed, /bin/sh for the preStop
# hook); "visemed:latest" below is a placeholder.
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: visemed
data:
  visemed.json: |
    // "instance": not set: the host name, which is the pod's name.
    {
      "listen": {"address": "0.0.0.0", "port": 7681},
      // Beyond loopback tokens are required: a token_file from the Secret.
      // HAProxy's checks (/readyz) need none.
      "auth": {"token_file": "/etc/visemed/tokens/tokens.json"},
      // below terminationGracePeriodSeconds, with room for the close
      "drain_timeout_s": 30,
      // one daemon per core: about 600 sessions (docs/BENCHMARKS.md)
      "limits": {"max_sessions": 600}
    }
  haproxy.cfg: |
    global
        maxconn 4000
    resolvers k8s
        parse-resolv-conf
        hold valid 5s
    defaults
        mode http
        timeout connect 2s
        timeout client 10s
        timeout server 10s
        timeout tunnel 1h
        timeout client-fin 5s
        timeout server-fin 5s
    frontend visemed
        bind :7680
        default_backend daemons
    backend daemons
        balance uri path-only
        hash-type consistent
        option httpchk
        http-check send meth GET uri /readyz
        http-check expect status 200
        default-server check inter 1s fall 2 rise 2
        # One line per pod of the StatefulSet, by its stable name: every
        # HAProxy replica then has the same servers in the same order and
        # hashes a session id to the same daemon (HAProxy 2.6 keys its
        # consistent hash on the server, not its address; a server-template
        # filled from DNS could number the pods differently in each
        # replica).  More replicas: more lines.
        server visemed-0 visemed-0.visemed-daemons.default.svc.cluster.local:7681 resolvers k8s init-addr none
        server visemed-1 visemed-1.visemed-daemons.default.svc.cluster.local:7681 resolvers k8s init-addr none
        server visemed-2 visemed-2.visemed-daemons.default.svc.cluster.local:7681 resolvers k8s init-addr none
---
# A rolling update replaces one pod at a time (highest ordinal first) and
# waits for the new one to be ready (/readyz) before the next: each old pod
# drains in its preStop hook while the others take the new sessions.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: visemed
spec:
  serviceName: visemed-daemons
  replicas: 3
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app: visemed}
  updateStrategy:
    type: RollingUpdate
  template:
    metadata:
      labels: {app: visemed}
    spec:
      # drain_timeout_s (30) + the close and the preStop's polling
      terminationGracePeriodSeconds: 45
      containers:
        - name: visemed
          image: visemed:latest
          args: ["serve", "--config", "/etc/visemed/visemed.json"]
          ports:
            - {name: ws, containerPort: 7681}
          resources:
            requests: {cpu: "1", memory: 256Mi}
            limits: {cpu: "1", memory: 512Mi}
          readinessProbe:
            httpGet: {path: /readyz, port: ws}
            periodSeconds: 2
            failureThreshold: 1
          # longer than drain_timeout_s: /healthz says 503 during a drain too
          livenessProbe:
            httpGet: {path: /healthz, port: ws}
            periodSeconds: 10
            failureThreshold: 6
          lifecycle:
            # Kubernetes sends SIGTERM once preStop returns: drain first
            # (SIGQUIT to the daemon, pid 1) and wait until it has exited.
            preStop:
              exec:
                command: ["/bin/sh", "-c", "kill -QUIT 1; while kill -0 1 2>/dev/null; do sleep 1; done"]
          volumeMounts:
            - {name: config, mountPath: /etc/visemed/visemed.json, subPath: visemed.json}
            - {name: tokens, mountPath: /etc/visemed/tokens, readOnly: true}
      volumes:
        - name: config
          configMap: {name: visemed}
        - name: tokens
          secret: {secretName: visemed-tokens}
---
# The daemons, one DNS name each (visemed-0.visemed-daemons...).  Names of
# pods that are not ready are published too: a draining daemon's name must
# keep resolving while its utterances finish; HAProxy's /readyz checks,
# not DNS, take it out of the hash.
apiVersion: v1
kind: Service
metadata:
  name: visemed-daemons
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector: {app: visemed}
  ports:
    - {name: ws, port: 7681, targetPort: ws}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: visemed-haproxy
spec:
  replicas: 2
  selector:
    matchLabels: {app: visemed-haproxy}
  template:
    metadata:
      labels: {app: visemed-haproxy}
    spec:
      containers:
        - name: haproxy
          image: haproxy:2.6
          ports:
            - {name: ws, containerPort: 7680}
          readinessProbe:
            tcpSocket: {port: ws}
          volumeMounts:
            - {name: config, mountPath: /usr/local/etc/haproxy/haproxy.cfg, subPath: haproxy.cfg}
      volumes:
        - name: config
          configMap: {name: visemed}
---
# What clients connect to: ws://visemed:7680/v1/sessions/{id}.  Both
# HAProxy replicas hash alike (the same servers by name), so a session id
# reaches the same daemon through either.
apiVersion: v1
kind: Service
metadata:
  name: visemed
spec:
  selector: {app: visemed-haproxy}
  ports:
    - {name: ws, port: 7680, targetPort: ws}
