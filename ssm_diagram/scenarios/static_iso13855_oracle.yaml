# The §9 static ISO 13855 trial with the oracle tracker: ground-truth people
# behind the tracked-objects port, to test the SSM chain apart from perception.
name: static_iso13855_oracle
description: "NISTIR 7851 §9 static ISO 13855 trial, oracle tracker"
tracker: !OracleTracker {}
