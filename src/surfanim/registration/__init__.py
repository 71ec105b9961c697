"""Registration: 3D video (a mesh per frame) onto one template, as 4D video.

:mod:`~surfanim.registration.deform` fits the template to one frame, coarse (an embedded
deformation graph, by Gauss-Newton) to fine (Laplacian detail); closest points come from
:mod:`surfanim.shape.proximity`. :mod:`~surfanim.registration.order` orders the frames of a
database along a minimum spanning tree of their shape distances, so each frame starts from its
most similar registered one.
"""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "deform": [
            "FitParams",
            "FitResult",
            "NodeState",
            "Template",
            "fit_frame",
            "make_template",
            "predict",
            "rigid_state",
        ],
        "order": ["registration_order"],
    },
)
