"""The design pipeline: design files, stages, the runner and run folders.

Design files
    :func:`load_design` (TOML -> frozen :class:`Design`, every error collected in
    :class:`DesignErrors`), :func:`parse_design`, :func:`design_to_toml`,
    :func:`design_hash`, :func:`with_seed`, :func:`with_changes`, :func:`schema_markdown`, :data:`METRICS`.
Stages (plain functions from values to frozen :class:`StageResult`)
    :func:`build_vehicle`, :func:`build_model`, :func:`synthesise`, :func:`reduce_order`,
    :func:`certify`, :func:`verify`; :data:`STAGES` is their order.
Runner and run folders
    :func:`run` (stages + run folder + report), :func:`run_stages` (no files),
    :class:`RunResult`, :class:`Check`, :class:`Stage`, :func:`load_run`, :class:`SavedRun`.
"""

from ._runfolder import SavedRun, load_run  # run folders
from ._runner import Check, RunResult, Stage, StageRecord, run, run_stages  # the runner
from ._spec import (METRICS, SCHEMA_VERSION, CertificatesSpec, ControllerSpec, Design,  # design files
                    DesignErrors, FaultSpec, InitialStatesSpec, ModelSpec, NoiseSpec,
                    ReductionSpec, ReportSpec, RequirementSpec, ScalingSpec, SynthesisSpec,
                    TargetSpec, VehicleSpec, VerificationSpec, WeightSpec, WindSpec,
                    design_hash, design_to_toml, load_design, parse_design, schema_markdown,
                    with_changes, with_seed)
from ._stages import (STAGES, StageResult, build_model, build_vehicle, certify,  # stages
                      reduce_order, synthesise, verify)

__all__ = [
    "load_design", "parse_design", "design_to_toml", "design_hash", "with_seed", "with_changes",
    "schema_markdown", "METRICS", "SCHEMA_VERSION", "Design", "DesignErrors", "VehicleSpec",
    "ModelSpec", "TargetSpec", "WeightSpec", "ScalingSpec", "SynthesisSpec", "ReductionSpec",
    "CertificatesSpec", "ControllerSpec", "InitialStatesSpec", "WindSpec", "NoiseSpec", "FaultSpec",
    "RequirementSpec", "VerificationSpec", "ReportSpec",
    "build_vehicle", "build_model", "synthesise", "reduce_order", "certify", "verify",
    "STAGES", "StageResult",
    "run", "run_stages", "RunResult", "Check", "Stage", "StageRecord", "load_run", "SavedRun",
]
