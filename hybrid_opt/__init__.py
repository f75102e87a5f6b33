"""hybrid_opt: singularity-free, time-optimal motion planning for a hexapod carrying a tripod.

Units everywhere: mm, rad, s. Poses are ``[x, y, z, alpha, beta, gamma]`` of the end-effector
relative to home, ``R = Rx(alpha) Ry(beta) Rz(gamma)`` (docs/model.md).

The public names are declared once, in ``__init__.pyi``, and loaded on first use:
``import hybrid_opt`` imports none of the pipeline, so ``hybrid-opt check`` pays for none of
the planners' CasADi or the figures' matplotlib. Each stage is a subpackage with one public
door (``hybrid_opt.problem``, ``kinematics``, ``paths``, ``certify``, ``planners``,
``timing``, ``outputs``, ``runs``), also reachable as an attribute.
"""

import lazy_loader as _lazy

__version__ = "0.1.0"

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
