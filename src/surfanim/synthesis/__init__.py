"""Concatenative synthesis along a planned path through a Surface Motion Graph."""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "concat": ["TransitionBlend", "concatenate"],
        "plan": ["Interval", "Plan", "parse_key", "plan_path"],
        "plots": ["plot_synthesis"],
        "quality": ["foot_sliding", "quality_report"],
        "sources": ["frame_sources"],
    },
)
