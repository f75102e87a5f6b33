"""Certification: the singularity-free condition on poses, the dense check of a path, and the
interval proofs over every u in [0, 1] and over every Delta of an end pose.

"Certified" means the dense check passed and every margin was proven non-negative for every
u; "proven infeasible" is a proof over every Delta within ``delta_bounds`` (an interval for a
scalar Delta, a box for a per-freedom one).
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_box_kernels": ["prepare_box_kernels"],
        "_certificate": ["Certificate", "DENSE_FACTOR", "certify_path", "dense_u"],
        "_condition": ["PoseCheck", "Violation", "check_poses", "joint_label", "pair_label"],
        "_delta_set": ["DeltaSet", "delta_admissible_set"],
        "_pose_batch": ["delta_sets_batch"],
        "_sign_proof": ["SignProof", "prove_ratio_negative"],
    },
)
