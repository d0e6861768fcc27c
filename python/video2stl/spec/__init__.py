"""The specification layer (paper Sec. 4.1–4.2): ontology, strict PSTL bank, the two VLM stages.

Modules: :mod:`.ontology` (versioned roles and typed predicates), :mod:`.grammar` (allowed
formula forms), :mod:`.trace_models` / :mod:`.bank_models` (pydantic models of the Stage-1 and
Stage-2 JSON), :mod:`.validator` (the strict bank validator), :mod:`.banks` (the paper's
embedded banks), :mod:`.prompts`, :mod:`.video`, :mod:`.client`, :mod:`.cache` and
:mod:`.stages` (the VLM stages), :mod:`.schemas` (JSON-schema export). See ``docs/SPEC.md``.
"""
