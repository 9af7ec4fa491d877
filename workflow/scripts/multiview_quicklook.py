"""Rule multiview_quicklook: the followed person's contact sheet and elbow plot."""

from pathlib import Path

from exoadapt.runtime import run_rule
from exoadapt.video.multiview import MultiviewSettings
from exoadapt.video.multiview_run import MultiviewInputs, run_quicklook


def main(smk, log):
    block = dict(smk.params.settings)
    block.pop("temporal")
    files = MultiviewInputs(
        people=tuple(map(Path, smk.input.people)),
        cameras=tuple(smk.params.cameras),
        calibration=Path(smk.input.calibration),
        videos=tuple(map(Path, smk.input.videos)),
    )
    run_quicklook(
        files,
        follow=smk.params.follow,
        follow_point=smk.params.follow_point,
        offsets=smk.params.offsets,
        settings=MultiviewSettings(**block),
        sheet=Path(smk.output.sheet),
        elbow=Path(smk.output.elbow),
    )
    log.info("%s, %s", smk.output.sheet, smk.output.elbow)


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
