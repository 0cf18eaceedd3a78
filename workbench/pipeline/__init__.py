"""The design pipeline: design files, controller kinds, stages, the runner.

Design files (schema version 2)
    :func:`load_design` (TOML -> frozen, validated :class:`Design`; every error
    collected in :class:`DesignErrors`), :func:`parse_design`, :func:`design_to_toml`,
    :func:`design_hash`, :func:`with_seed`, :func:`with_changes`, :func:`json_schema`,
    :func:`schema_markdown`, :data:`METRICS`.
Controller kinds (one module each in ``pipeline/kinds/``)
    :func:`all_kinds`, :func:`get_kind`, :class:`Kind`, :class:`VariantStage`,
    :class:`VariantContext`, :func:`register`.
Stages (plain functions from values to typed frozen results)
    :func:`build_vehicle`, :func:`build_model`, :func:`variant_context`,
    :func:`run_variant`, :func:`verify`; :func:`design_stages` lists them for a design.
Campaigns
    :class:`CampaignSpec` (``[campaign]``), :func:`run_design_campaign` (the ``campaign``
    stage), :func:`failure_interval` (Wilson and Clopper–Pearson intervals).
Runner
    :func:`run` (stages + run folder, with a ``finalize`` hook for the report),
    :func:`run_stages` (no files), :class:`RunResult`, :class:`Stage`, :class:`StageRecord`.

Examples
--------
>>> from pathlib import Path
>>> import workbench as wb
>>> from workbench import pipeline
>>> d = pipeline.load_design(Path(wb.__file__).parents[1] / "designs" / "crazyflie_wind_pd.toml")
>>> d.name, list(d.controllers), list(d.scenarios)
('crazyflie_wind_pd', ['pd', 'adaptive'], ['step', 'hold'])
"""

from ._campaign import (  # campaigns
    CampaignParameters,
    CampaignResult,
    CampaignSpec,
    Distribution,
    draw_parameters,
    failure_interval,
    run_design_campaign,
)
from ._kinds import Kind, VariantContext, VariantStage, all_kinds, get_kind, register  # kinds
from ._results import FlightResult, ModelResult, VehicleResult, VerificationResult  # results
from ._runner import (
    RunResult,
    Stage,
    StageRecord,
    design_stages,
    provenance,  # the runner
    run,
    run_stages,
)
from ._spec import (
    FIDELITIES,
    METRICS,
    SCHEMA_VERSION,
    Design,
    DesignErrors,  # design files
    InitialStatesSpec,
    ModelSpec,
    NoiseSpec,
    ReportSpec,
    RequirementSpec,
    ScenarioSpec,
    SimulationSpec,
    VehicleSpec,
    WindSpec,
    design_hash,
    design_to_toml,
    estimate_cost,
    json_schema,
    load_design,
    parse_design,
    schema_markdown,
    with_changes,
    with_seed,
)
from ._stages import build_model, build_vehicle, run_variant, variant_context, verify  # stages

__all__ = [
    "load_design",
    "parse_design",
    "design_to_toml",
    "estimate_cost",
    "design_hash",
    "with_seed",
    "with_changes",
    "json_schema",
    "schema_markdown",
    "METRICS",
    "SCHEMA_VERSION",
    "FIDELITIES",
    "Design",
    "DesignErrors",
    "VehicleSpec",
    "ModelSpec",
    "SimulationSpec",
    "NoiseSpec",
    "ScenarioSpec",
    "InitialStatesSpec",
    "WindSpec",
    "RequirementSpec",
    "ReportSpec",
    "all_kinds",
    "get_kind",
    "Kind",
    "VariantStage",
    "VariantContext",
    "register",
    "build_vehicle",
    "build_model",
    "variant_context",
    "run_variant",
    "verify",
    "VehicleResult",
    "ModelResult",
    "FlightResult",
    "VerificationResult",
    "run",
    "run_stages",
    "design_stages",
    "provenance",
    "RunResult",
    "Stage",
    "StageRecord",
    "CampaignSpec",
    "CampaignParameters",
    "Distribution",
    "CampaignResult",
    "run_design_campaign",
    "draw_parameters",
    "failure_interval",
]
