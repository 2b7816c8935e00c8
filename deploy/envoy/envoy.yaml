# Envoy in front of tpose replicas: ring-hash on the `x-session-key` header pins every stream of
# a client to one replica (its tracks' LSTM states live there). Not run here (no Envoy binary);
# tests/deploy.rs parses it and checks the hash policy, ports and timeouts.
static_resources:
  listeners:
    - name: grpc
      address:
        socket_address: { address: 0.0.0.0, port_value: 8080 }
      filter_chains:
        - filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: tpose
                codec_type: HTTP2
                # Sessions are long and may be quiet: no idle cut-off.
                stream_idle_timeout: 0s
                http2_protocol_options:
                  connection_keepalive: { interval: 30s, timeout: 10s }
                route_config:
                  name: tpose
                  virtual_hosts:
                    - name: tpose
                      domains: ["*"]
                      routes:
                        - match: { prefix: "/" }
                          route:
                            cluster: tpose
                            timeout: 0s
                            hash_policy:
                              - header: { header_name: x-session-key }
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
  clusters:
    - name: tpose
      type: STRICT_DNS
      lb_policy: RING_HASH
      ring_hash_lb_config: { minimum_ring_size: 1024 }
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config:
            http2_protocol_options: {}
      # The pods speak TLS (deploy/k8s/configmap.yaml): Envoy checks their certificate against
      # the CA mounted at /etc/envoy/tls/ca.crt. Clients' bearer tokens pass through.
      transport_socket:
        name: envoy.transport_sockets.tls
        typed_config:
          "@type": type.googleapis.com/envoy.extensions.transport_sockets.tls.v3.UpstreamTlsContext
          sni: tpose-headless.tpose.svc
          common_tls_context:
            alpn_protocols: [h2]
            validation_context:
              trusted_ca: { filename: /etc/envoy/tls/ca.crt }
              match_typed_subject_alt_names:
                - san_type: DNS
                  matcher: { exact: tpose-headless.tpose.svc }
      # The headless Service gives one address per pod (deploy/k8s/service.yaml).
      load_assignment:
        cluster_name: tpose
        endpoints:
          - lb_endpoints:
              - endpoint:
                  address:
                    socket_address: { address: tpose-headless.tpose.svc.cluster.local, port_value: 50051 }
      health_checks:
        - timeout: 2s
          interval: 5s
          unhealthy_threshold: 2
          healthy_threshold: 1
          grpc_health_check: { service_name: tpose.v1.Predictor }
