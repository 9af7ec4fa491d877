"""Rule multiview_to_smpl: every view's people to one person's MotionClip."""

from pathlib import Path

from exoadapt.runtime import run_rule
from exoadapt.video.multiview import MultiviewSettings
from exoadapt.video.multiview_clip import TemporalSettings
from exoadapt.video.multiview_run import MultiviewInputs, run_multiview
from exoadapt.video.to_smpl import VideoSettings


def main(smk, log):
    block = dict(smk.params.settings)
    temporal = TemporalSettings(**block.pop("temporal"))
    files = MultiviewInputs(
        people=tuple(map(Path, smk.input.people)),
        cameras=tuple(smk.params.cameras),
        calibration=Path(smk.input.calibration),
        videos=tuple(map(Path, smk.input.videos)),
    )
    clip = run_multiview(
        files,
        Path(smk.output.clip),
        Path(smk.output.report),
        performer=smk.params.performer,
        task=smk.params.task,
        follow=smk.params.follow,
        follow_point=smk.params.follow_point,
        offsets=smk.params.offsets,
        settings=MultiviewSettings(**block),
        temporal=temporal,
        video_settings=VideoSettings(**smk.params.video_settings),
    )
    extra = clip.meta.extra
    log.info(
        "%s: person %d of %d, reading %r, reprojection median %.1f px, bone length CV %s",
        smk.wildcards.clip,
        extra["person"],
        extra["people"],
        extra["calibration_reading"],
        extra["reprojection"]["reprojection_px_median"],
        extra["bone_length_cv"],
    )


run_rule(snakemake, main)  # noqa: F821 (injected by Snakemake)
