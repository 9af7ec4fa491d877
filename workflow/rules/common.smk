# Shared by every stage: config validation (with defaults), the task and cohort catalogue,
# the study selection, and the input functions that list each target's files.

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from exoadapt.catalogue import read_catalogue, resolve_study
from exoadapt.errors import InputError
from exoadapt.paths import file_digest, input_path
from exoadapt.motion.library import SYNTHETIC_SOURCE, synthetic_plan
from exoadapt.motion.sources import real_sources
from exoadapt.video.sources import (
    MULTIVIEW_SOURCE,
    VIDEO_SOURCE,
    multiview_sources,
    video_settings,
    video_sources,
)
from exoadapt.schema import describe, validation_error_in

REPO = Path(workflow.basedir)

# The chain every result waits for (motion, retargeting, dataset, training, evaluation)
# goes first whenever it has a job ready; the sessions that need no trained model (the
# demonstrations, the unassisted baselines) fill the core that single-threaded training
# leaves free, instead of holding the chain up while both cores are busy.
CRITICAL_PATH_PRIORITY = 10


def _config_sources():
    files = [REPO / "config" / "config.yaml", *workflow.config_settings.configfiles]
    names = [str(Path(f).relative_to(REPO)) if Path(f).is_relative_to(REPO) else str(f) for f in files]
    if workflow.config_settings.config:
        names.append("--config")
    return " + ".join(dict.fromkeys(names))


try:
    validate(config, schema="../schemas/config.schema.yaml")
except WorkflowError as failure:
    error = validation_error_in(failure)
    if error is None:
        raise
    key, problem = describe(error)
    raise WorkflowError(f"{_config_sources()}: {key}: {problem}") from None


TASKS_FILE = input_path(config["catalogue"]["tasks"], REPO)
COHORT_FILE = input_path(config["catalogue"]["cohort"], REPO)
TWIN_FILE = input_path(config["catalogue"]["twin"], REPO)

try:
    CATALOGUE = read_catalogue(TASKS_FILE, COHORT_FILE)
    STUDY = resolve_study(config["study"], CATALOGUE, source=_config_sources())
except InputError as failure:
    raise WorkflowError(str(failure)) from None

MLFLOW_READY = "results/mlflow/store.ready"

PAPER_FIGURES = [
    "results/tables/task_catalogue.csv",
    "results/tables/task_catalogue.tex",
    "results/tables/cohort.csv",
    "results/tables/cohort.tex",
    "results/figures/cohort.pdf",
    "results/figures/cohort.png",
]


def subject_outputs(subject, sessions=True):
    """Everything one evaluation subject's target builds: the profile and, with
    ``sessions``, each study task's sessions and summary (workflow/rules/sessions.smk)."""
    outputs = [f"results/subjects/{subject}/profile.json"]
    if sessions:
        outputs += [f"results/subjects/{subject}/{task}/summary.json" for task in STUDY.task_ids]
        # A policy per scored trial; the twin's sEMG and metabolic power (sessions.smk).
        outputs += [f"results/subjects/{subject}/{task}/policies" for task in STUDY.task_ids]
        outputs += [
            f"results/subjects/{subject}/{task}/physiology"
            for task in STUDY.task_ids
            if (subject, task) in PHYSIOLOGY_UNITS
        ]
    return outputs


# Motion: the synthetic library's plan and the real recordings to import (config motion).
try:
    SYNTHETIC = synthetic_plan(config["motion"]["synthetic"], CATALOGUE, _config_sources())
    REAL_SOURCES = {
        (entry.source, entry.clip): entry
        for entry in real_sources(
            config["motion"]["real"], REPO, CATALOGUE.tasks.ids, _config_sources()
        )
    }
except InputError as failure:
    raise WorkflowError(str(failure)) from None

try:
    VIDEO_CLIPS = {
        entry.clip: entry
        for entry in video_sources(
            config["video"]["clips"], REPO, CATALOGUE.tasks.ids, _config_sources()
        )
    }
except InputError as failure:
    raise WorkflowError(str(failure)) from None
try:
    MULTIVIEW_CLIPS = {
        entry.clip: entry
        for entry in multiview_sources(
            config["video"]["multiview"],
            REPO,
            CATALOGUE.tasks.ids,
            _config_sources(),
            taken=list(VIDEO_CLIPS),
        )
    }
except InputError as failure:
    raise WorkflowError(str(failure)) from None
# Every real recording of the study, motion capture, video and multi-view video, by (source,
# clip), each kind in config order: what the motion index, retargeting, the person models,
# the dataset's shards, the quick looks, the accuracy report, the sessions' recorded intents
# and the real-recording evaluation take.
REAL_RECORDINGS = {
    **REAL_SOURCES,
    **{(VIDEO_SOURCE, clip): entry for clip, entry in VIDEO_CLIPS.items()},
    **{(MULTIVIEW_SOURCE, clip): entry for clip, entry in MULTIVIEW_CLIPS.items()},
}
VIDEO_SETTINGS = video_settings(config["video"]["settings"])
POSE_PYTHON = REPO / ".venv-pose" / "bin" / "python"
ESTIMATOR_CODE_DIGEST = file_digest(
    REPO / "src/exoadapt/video" / name for name in ("estimate.py", "tracks.py", "landmarks.py")
)

SYNTHETIC_CLIPS = [
    f"results/motion/{SYNTHETIC_SOURCE}/{name}.npz" for name in SYNTHETIC.all_clip_names()
]
REAL_CLIPS = [entry.output for entry in REAL_RECORDINGS.values()]
MOTION_SOURCES = sorted({SYNTHETIC_SOURCE, *(source for source, _ in REAL_RECORDINGS)})
def retarget_outputs(motion_clips):
    return [
        path.replace("results/motion/", "results/retarget/", 1).replace(".npz", suffix)
        for path in motion_clips
        for suffix in (".npz", ".parquet")
    ]


# Synthetic clips are retargeted one job per performer (rule retarget_performer), the rest
# one job per clip (rule retarget_clip).
RETARGET_OUTPUTS = retarget_outputs(REAL_CLIPS)
SYNTHETIC_RETARGET_OUTPUTS = retarget_outputs(SYNTHETIC_CLIPS)


def synthetic_performer_files(stage, suffix):
    """One synthetic performer's files of a stage, in plan order, with a {performer} wildcard."""
    return [
        f"results/{stage}/{SYNTHETIC_SOURCE}/{name}{suffix}"
        for name in SYNTHETIC.clip_names("{performer}")
    ]


def source_keypoint_window(source):
    """The jitter filter for a motion source (config retarget.keypoint_window_s)."""
    windows = config["retarget"]["keypoint_window_s"]
    return float(windows.get(source, windows.get("default", 0.0)))


def keypoint_window(wildcards):
    """source_keypoint_window of a rule's {source}."""
    return source_keypoint_window(wildcards.source)


# The MuJoCo models (results/models/): one per person of the cohort that a clip is
# retargeted onto; a recording of anyone else gets a model with its own bone lengths,
# written beside it as results/models/{source}/{clip}.xml.
def person_model(performer):
    return f"results/models/{performer}.xml"


def recording_performer(source, clip):
    return REAL_RECORDINGS[(source, clip)].performer


def recording_model_input(wildcards):
    """The person model a recording is retargeted onto, if its performer is in the cohort."""
    performer = recording_performer(wildcards.source, wildcards.clip)
    return [person_model(performer)] if performer in CATALOGUE.cohort.ids else []


PERSON_MODELS = sorted(
    {person_model(p) for p in SYNTHETIC.performers}
    | {
        person_model(entry.performer)
        for entry in REAL_RECORDINGS.values()
        if entry.performer in CATALOGUE.cohort.ids
    }
)
RECORDING_MODELS = [
    path.replace("results/retarget/", "results/models/", 1).replace(".npz", ".xml")
    for path in RETARGET_OUTPUTS
    if path.endswith(".npz")
]


# The retargeting checked against ground truth where a clip carries an elbow angle (the
# synthetic library's imposed one, the recorded one of the real formats that have it); every
# other real recording (the videos, most motion capture) is listed as having none.
ACCURACY_CLIPS = [(SYNTHETIC_SOURCE, name) for name in SYNTHETIC.all_clip_names()] + list(
    REAL_RECORDINGS
)


MOTION_OUTPUTS = [
    "results/motion/index.csv",
    "results/motion/quicklook_synthetic.png",
    *(["results/motion/quicklook_real.png"] if REAL_CLIPS else []),
    *[f"results/video/{clip}/contact_sheet.png" for clip in VIDEO_CLIPS],
]


def video_entry(wildcards):
    """The config entry of a video, by its clip."""
    return VIDEO_CLIPS[wildcards.clip]


def multiview_entry(wildcards):
    """The config entry of a multi-view recording, by its clip."""
    return MULTIVIEW_CLIPS[wildcards.clip]


def real_entry(wildcards):
    """The config entry of a real recording, by its output's source and clip."""
    return REAL_SOURCES[(wildcards.source, wildcards.clip)]
