# Written by `python -m surfanim._lazy` from this package's lazy exports, for type
# checkers and editors (the names resolve at run time through __getattr__): do not edit.

from surfanim.synthesis.concat import TransitionBlend as TransitionBlend
from surfanim.synthesis.concat import concatenate as concatenate
from surfanim.synthesis.plan import Interval as Interval
from surfanim.synthesis.plan import Plan as Plan
from surfanim.synthesis.plan import parse_key as parse_key
from surfanim.synthesis.plan import plan_path as plan_path
from surfanim.synthesis.plots import plot_synthesis as plot_synthesis
from surfanim.synthesis.quality import foot_sliding as foot_sliding
from surfanim.synthesis.quality import quality_report as quality_report
from surfanim.synthesis.sources import frame_sources as frame_sources

__all__ = [
    "Interval",
    "Plan",
    "TransitionBlend",
    "concatenate",
    "foot_sliding",
    "frame_sources",
    "parse_key",
    "plan_path",
    "plot_synthesis",
    "quality_report",
]
