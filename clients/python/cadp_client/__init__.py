"""cadp_client: Python client for cadp-server (CADP multi-agent RL over gRPC).

>>> from cadp_client import Client
>>> with Client("127.0.0.1:50051") as client:
...     with client.create_environments("matrix/penalty", count=4, seed=1) as envs:
...         batch = envs.reset()
...         batch = envs.step([[0, 0]] * 4)
...         print(batch.reward)
"""
from cadp_client.client import (Batch, CadpError, Client, DEFAULT_ADDRESS, EnvSpec, Environments,
                                Scenario)

from cadp_client.runs import ActResult, Run

__all__ = ["ActResult", "Batch", "CadpError", "Client", "DEFAULT_ADDRESS", "EnvSpec",
           "Environments", "Run", "Scenario"]
