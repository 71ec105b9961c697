"""The operations a user runs, one module each, as the command line runs them.

Each operation is a frozen request record that checks itself when it is made (a value out of
range is a :class:`~surfanim.errors.ParameterError` naming the field, which the command line
prints as its option), one function ``run(source, request) -> Result``, and a frozen result
record that carries what the run made and gives its report with ``to_json()``. The command
line parses its options into the request and calls the same ``run``; a result folder writes
the result (:meth:`surfanim.outputs.ResultFolder.add_result`).

===========  ==========================  =======================
operation    request                     result
===========  ==========================  =======================
synthesize   :class:`SynthesisRequest`   :class:`SynthesisResult`
blend        :class:`BlendRequest`       :class:`BlendResult`
ingest       :class:`IngestRequest`      :class:`IngestResult`
capture      :class:`CaptureRequest`     :class:`CaptureResult`
spaces       :class:`SpacesRequest`      :class:`SpacesResult`
render       :class:`RenderRequest`      :class:`RenderResult`
play         :class:`PlayRequest`        :class:`PlayResult`
register     :class:`RegisterRequest`    :class:`RegisterResult`
===========  ==========================  =======================
"""

from surfanim._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "synthesize": ["SynthesisRequest", "SynthesisResult", "run_synthesis"],
        "blend": ["BlendRequest", "BlendResult", "run_blend"],
        "register": ["RegisterRequest", "RegisterResult", "RegisteredSequence", "run_register"],
        "play": ["PlayRequest", "PlayResult", "run_play"],
        "capture": ["CaptureRequest", "CaptureResult", "run_capture"],
        "render": ["RenderRequest", "RenderResult", "run_render"],
        "spaces": ["SpacesRequest", "SpacesResult", "run_spaces"],
        "ingest": ["IngestRequest", "IngestResult", "IngestedSequence", "run_ingest"],
    },
)
