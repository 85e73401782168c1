# buf configuration for the cadp.v1 API: `tools/node_modules/.bin/buf lint protos` is clean.
# STANDARD lint (buf's former DEFAULT) with two exceptions, each deliberate:
#  - ENUM_VALUE_PREFIX in tensor.proto: the enum is named DType (as in dm_env_rpc and the design)
#    and its values keep the spelling people know and type in JSON, DTYPE_FLOAT32, rather than
#    buf's derived prefix D_TYPE_.
#  - RPC_RESPONSE_STANDARD_NAME in training.proto: WatchRun is a server stream whose messages are
#    events; `stream RunEvent` names them for what they are (design section 3) instead of a
#    WatchRunResponse wrapper around one event.
# FILE-level breaking-change detection: later issues extend the protos compatibly.
version: v2
modules:
  - path: .
lint:
  use:
    - STANDARD
  ignore_only:
    ENUM_VALUE_PREFIX:
      - cadp/v1/tensor.proto
    RPC_RESPONSE_STANDARD_NAME:
      - cadp/v1/training.proto
breaking:
  use:
    - FILE
