"""The protocol warm-up readies every kernel for the types the message path passes them."""

import numba
import numpy as np

from protocol import messages as M
from protocol import units, validation
from protocol.kernel_warmup import warm_up


def _signatures():
    return {f"{module.__name__}.{name}": set(obj.signatures) for module in (units, validation)
            for name, obj in vars(module).items() if isinstance(obj, numba.core.registry.CPUDispatcher)}


def test_the_message_path_compiles_nothing_after_the_warm_up(origin):
    warm_up()
    before = _signatures()
    cov = np.diag([4.0, 4.0, 1.0, 1.0])
    cov[0, 1] = cov[1, 0] = 0.5
    estimate = M.TargetEstimate(1.0, 2, [10.0, -5.0], [1.0, 0.0], cov.tolist(), 0.5)
    claim = M.PathClaim(1.0, 3, 2, 1.5, 0, M.NO_TARGET, np.array([100, -50]))
    for message in (estimate, claim):
        M.from_mavlink(message.to_mavlink(origin), origin)
    M.TargetEstimate(1.0, 2, [0.0, 0.0], [0.0, 0.0], np.asfortranarray(cov.astype(np.float32)))
    origin.to_ned(origin.lat_deg, origin.lon_deg, 0)
    added = {name: sigs - before[name] for name, sigs in _signatures().items() if sigs - before[name]}
    assert not added
    assert all(before.values())  # every kernel was called by the warm-up
