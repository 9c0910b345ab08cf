# The campus overlay: your endpoints and the secrets (files made by
#   python deploy/compose/init_secrets.py --out deploy/k8s/overlays/campus/secrets --cameras cam1,cam2 \
#       --broker-name emqx.emqx.svc.cluster.local --broker-name mqtt.campus.example
# then edit config_api_database_url / redis_url to your PostgreSQL and Redis, and put the InfluxDB token
# for the campus bucket in influxdb_token). Apply with `kubectl apply -k deploy/k8s/overlays/campus`.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
images:
  - name: campustrack
    newName: registry.example.edu/campustrack
    newTag: 0.1.0
patches:
  - path: endpoints.yaml
secretGenerator:
  - name: campustrack-secrets
    options:
      disableNameSuffixHash: false
    files:
      - secrets/mqtt_ca_cert
      - secrets/mqtt_password_config-api
      - secrets/mqtt_password_reid
      - secrets/mqtt_password_ingest
      - secrets/mqtt_password_ingest-consumer
      - secrets/mqtt_password_health-config-api
      - secrets/mqtt_password_health-reid
      - secrets/mqtt_password_health-ingest
      - secrets/config_api_database_url
      - secrets/redis_url
      - secrets/influxdb_token
replicas:
  - name: reid
    count: 2
  - name: ingest
    count: 2
