"""cadp_client: Python client for cadp-server (CADP multi-agent RL over gRPC).

>>> from cadp_client import Client
>>> with Client("127.0.0.1:50051") as client:
...     with client.create_environments("matrix/penalty", count=4, seed=1) as envs:
...         batch = envs.reset()
...         batch = envs.step([[0, 0]] * 4)
...         print(batch.reward)
"""
# Modules, each importing only those below it: client (Client, Environments) -> runs (Run) ->
# types (the returned values, CadpError) -> tensors -> _proto; hosting (host, client-hosted
# environments) -> types; policy, plot and __main__ beside.
from cadp_client.client import Client, Environments
from cadp_client.hosting import Host, PettingZooParallel, host
from cadp_client.runs import Run
from cadp_client.types import ActResult, Batch, CadpError, DEFAULT_ADDRESS, EnvSpec, Scenario

__all__ = ["ActResult", "Batch", "CadpError", "Client", "DEFAULT_ADDRESS", "EnvSpec",
           "Environments", "Host", "PettingZooParallel", "Run", "Scenario", "host"]
