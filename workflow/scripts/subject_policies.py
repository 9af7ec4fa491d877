"""Rule subject_policies: one adapted policy per scored trial (the t-SNE figures' samples),
the meta-learned model adapted on the elbow motion measured in each trial."""

from pathlib import Path

from exoadapt.analysis.paper_inputs import trial_trace
from exoadapt.control.prediction import read_normalisation
from exoadapt.io import atomic_write_json, write_npz
from exoadapt.meta.checkpoint import read_model_file
from exoadapt.runtime import run_rule
from exoadapt.subjects.adaptation import trial_policies
from exoadapt.subjects.protocol import SessionProtocol, read_unit


def main(smk, log):
    unit = read_unit(
        smk.input.profile, smk.input.tasks, smk.input.cohort, smk.wildcards.task, smk.params.seed
    )
    protocol = SessionProtocol.from_config(smk.params.protocol)
    labels = protocol.scored_labels()
    meta = read_model_file(Path(smk.input.model))
    normalisation, rate_hz = read_normalisation(Path(smk.input.manifest).parent)
    out = Path(smk.output[0])
    out.mkdir(parents=True, exist_ok=True)
    for arm in unit.arms:
        traces = [trial_trace(Path(smk.input.trials) / arm / label, label) for label in labels]
        features = trial_policies(
            meta, normalisation, rate_hz, [(trace.t_s, trace.q_rad) for trace in traces]
        )
        write_npz(out / f"{arm}.npz", features)  # reproducible bytes, never pickled
        log.info("%s arm: %d policies, one per scored trial", arm, len(labels))
    atomic_write_json(out / "policies.json", {"arms": list(unit.arms), "trials": labels})


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
