# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.registration.deform import FitParams as FitParams
from surfanim.registration.deform import FitResult as FitResult
from surfanim.registration.deform import NodeState as NodeState
from surfanim.registration.deform import Template as Template
from surfanim.registration.deform import fit_frame as fit_frame
from surfanim.registration.deform import make_template as make_template
from surfanim.registration.deform import predict as predict
from surfanim.registration.deform import rigid_state as rigid_state
from surfanim.registration.order import registration_order as registration_order

__all__ = [
    "FitParams",
    "FitResult",
    "NodeState",
    "Template",
    "fit_frame",
    "make_template",
    "predict",
    "registration_order",
    "rigid_state",
]
