# The dataset (paper section III-C): every retargeted clip's elbow trajectories in one long
# table, per-task shards split into support and query, and the manifest (shard sha256,
# counts, normalisation, the split rule, every dropped trajectory and why).

from exoadapt.dataset.contract import shard_path
from exoadapt.dataset.manifest import MANIFEST_NAME, TRAJECTORIES_NAME
from exoadapt.dataset.settings import DatasetSettings
from exoadapt.dataset.splits import planned_shards
from exoadapt.video.sources import VIDEO_SOURCE

DATASET_ROOT = "results/dataset"

# The rules between the settings (the schema checks each alone), checked at planning.
try:
    DatasetSettings.from_config(config["dataset"], config["retarget"]["rate_hz"])
except ValueError as failure:
    raise WorkflowError(f"{_config_sources()}: {failure}") from None

# Every clip that is retargeted, as (source, clip): the synthetic library, the real
# recordings, the videos, the multi-view videos. Clips without a task label are read too,
# and listed as dropped.
DATASET_CLIPS = (
    [(SYNTHETIC_SOURCE, name) for name in SYNTHETIC.all_clip_names()]
    + sorted(REAL_SOURCES)
    + [(VIDEO_SOURCE, clip) for clip in VIDEO_CLIPS]
    + [(MULTIVIEW_SOURCE, clip) for clip in MULTIVIEW_CLIPS]
)

# The shards those clips fill, known before any clip exists: (partition, task) for each
# performer and task of the synthetic plan and each labelled recording. A shard no clip
# can fill is not declared.
DATASET_SHARDS = planned_shards(
    CATALOGUE,
    [(performer, task) for performer in SYNTHETIC.performers for task in SYNTHETIC.tasks]
    + [
        (entry.performer, entry.task)
        for entry in REAL_RECORDINGS.values()
        if entry.task is not None
    ],
)

DATACARD = f"{DATASET_ROOT}/datacard.md"
DATACARD_FIGURE = "results/figures/dataset_distributions.png"
DATASET_OUTPUTS = [
    f"{DATASET_ROOT}/{TRAJECTORIES_NAME}",
    *[shard_path(DATASET_ROOT, partition, task).as_posix() for partition, task in DATASET_SHARDS],
    f"{DATASET_ROOT}/{MANIFEST_NAME}",
    DATACARD,
    DATACARD_FIGURE,
]


rule dataset:
    input:
        clips=[f"results/motion/{source}/{clip}.npz" for source, clip in DATASET_CLIPS],
        tables=[f"results/retarget/{source}/{clip}.parquet" for source, clip in DATASET_CLIPS],
        tasks=TASKS_FILE,
        cohort=COHORT_FILE,
    output:
        trajectories=f"{DATASET_ROOT}/{TRAJECTORIES_NAME}",
        shards=[
            shard_path(DATASET_ROOT, partition, task).as_posix()
            for partition, task in DATASET_SHARDS
        ],
        manifest=report(
            f"{DATASET_ROOT}/{MANIFEST_NAME}",
            caption="../report/dataset_manifest.rst",
            category="Dataset",
        ),
        datacard=report(
            DATACARD,
            caption="../report/dataset_datacard.rst",
            category="Dataset",
        ),
        figure=report(
            DATACARD_FIGURE,
            caption="../report/dataset_distributions.rst",
            category="Dataset",
        ),
    params:
        clips=[[source, clip] for source, clip in DATASET_CLIPS],
        shards=[[partition, task] for partition, task in DATASET_SHARDS],
        settings=config["dataset"],
        seed=config["seed"],
        rate_hz=config["retarget"]["rate_hz"],
        dpi=config["figures"]["dpi"],
    log:
        "results/logs/dataset/dataset.log",
    benchmark:
        "results/benchmarks/dataset/dataset.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/build_dataset.py"
