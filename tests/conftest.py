"""What the suites share: a Ray cluster of two nodes on this machine (``ray_cluster``).

Every Ray process the tests start binds 127.0.0.1 and nothing else: by default Ray gives each
node and driver the machine's own address, and ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, set
here before anything imports Ray and inherited by every process started from the tests, makes
it take the loopback address instead (``tests/test_cluster.py`` checks the listening sockets).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"

#: The head's health checks: a node that dies is declared dead in about a second, not Ray's
#: default of about fifteen (``tests/test_cluster.py`` kills one during a run).
HEALTH_CHECKS = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 300, "health_check_failure_threshold": 3}


@dataclass
class TwoNodes:
    """The session's cluster (``ray.cluster_utils.Cluster``): a head and a worker node of one
    CPU each, this process connected to it as a driver."""

    cluster: Any
    head: Any
    worker: Any

    @property
    def address(self) -> str:
        return self.cluster.address

    @property
    def node_ids(self) -> set[str]:
        return {self.head.node_id, self.worker.node_id}

    def add_node(self) -> Any:
        """One more node of one CPU (for a test to take away again with ``kill``)."""
        node = self.cluster.add_node(num_cpus=1)
        self.cluster.wait_for_nodes()
        return node

    def kill(self, node: Any) -> None:
        """Kills every process of ``node`` at once, as a machine that is switched off."""
        self.cluster.remove_node(node, allow_graceful=False)


@pytest.fixture(scope="session")
def ray_cluster() -> Any:
    """Starts the two nodes on first use and stops them at the end of the session. The nodes'
    workers import unirider from where this process does (the checkout's ``envs/`` under
    ``PYTHONPATH=envs``, or the installed wheel)."""
    pytest.importorskip("ray")
    import ray
    import unirider
    from ray.cluster_utils import Cluster

    saved = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(Path(unirider.__file__).resolve().parents[1]), *filter(None, [saved])]
    )
    cluster = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "include_dashboard": False, "_system_config": HEALTH_CHECKS},
    )
    try:
        worker = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, log_to_driver=False)
        yield TwoNodes(cluster, cluster.head_node, worker)
    finally:
        ray.shutdown()
        cluster.shutdown()
        if saved is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = saved
