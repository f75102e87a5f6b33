"""Paths in pose space: the paper's septic rest-to-rest polynomial, paths through waypoints,
the planned path type and rigorous enclosures of a path over intervals of u.

A planned path is ``pose(u)`` (mm, rad) and ``delta(u)`` for u in [0, 1]; its pieces (offset,
Delta, nominal) also enclose themselves and their u-derivatives on intervals, which is what
the proofs of :mod:`hybrid_opt.certify` bound.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach(
    __name__,
    submod_attrs={
        "_path_argument": ["require_path"],
        "_enclosure": ["PathEnclosure"],
        "_pieces": [
            "BumpPiece",
            "ConstantPiece",
            "PPolyPiece",
            "ProductPiece",
            "polynomial_piece",
        ],
        "_planned": ["PlannedPath", "offset_path", "rebuildable"],
        "_septic_path": ["nominal_poses", "sample_u", "septic"],
        "_splines": [
            "ClampedCubic",
            "OffsetFunction",
            "SplineFunction",
            "bspline_basis",
            "bump_polynomial",
            "offset_basis",
        ],
        "_waypoints": ["NominalPath", "nominal_of", "nominal_piece_of"],
    },
)
