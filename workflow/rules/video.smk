# Video to SMPL-24 keypoints. The pose estimator (MediaPipe BlazePose) runs with the pose
# environment's interpreter (.venv-pose, numpy < 2); the mapping to SMPL runs in the main one.


rule video_landmarks:
    input:
        video=lambda wildcards: video_entry(wildcards).path,
    output:
        "results/video/{clip}/landmarks.npz",
    wildcard_constraints:
        clip="|".join(VIDEO_CLIPS) or "no-video",
    params:
        python=str(POSE_PYTHON),
        src=str(REPO / "src"),
        follow=lambda wildcards: " ".join(video_entry(wildcards).estimator_arguments()),
        # The estimator runs as a module, not a Snakemake script: its code's digest makes a
        # change to it rerun the rule (rerun trigger on params).
        estimator_code=ESTIMATOR_CODE_DIGEST,
    log:
        "results/logs/video/{clip}/landmarks.log",
    benchmark:
        "results/benchmarks/video/{clip}/landmarks.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    shell:
        "PYTHONPATH={params.src:q} {params.python:q} -m exoadapt.video.estimate "
        "{input.video:q} {output:q} {params.follow} > {log:q} 2>&1"


rule video_to_smpl:
    input:
        "results/video/{clip}/landmarks.npz",
    output:
        "results/motion/video/{clip}.npz",
    wildcard_constraints:
        clip="|".join(VIDEO_CLIPS) or "no-video",
    params:
        task=lambda wildcards: video_entry(wildcards).task,
        performer=lambda wildcards: video_entry(wildcards).performer,
        settings=VIDEO_SETTINGS.to_params(),
    log:
        "results/logs/video/{clip}/to_smpl.log",
    benchmark:
        "results/benchmarks/video/{clip}/to_smpl.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/video_to_smpl.py"


rule video_contact_sheet:
    input:
        video=lambda wildcards: video_entry(wildcards).path,
        landmarks="results/video/{clip}/landmarks.npz",
    output:
        report(
            "results/video/{clip}/contact_sheet.png",
            caption="../report/video_contact_sheet.rst",
            category="Motion",
        ),
    wildcard_constraints:
        clip="|".join(VIDEO_CLIPS) or "no-video",
    params:
        python=str(POSE_PYTHON),
        src=str(REPO / "src"),
    log:
        "results/logs/video/{clip}/contact_sheet.log",
    benchmark:
        "results/benchmarks/video/{clip}/contact_sheet.tsv",
    threads: 1
    shell:
        "PYTHONPATH={params.src:q} {params.python:q} -m exoadapt.video.contact_sheet "
        "{input.video:q} {input.landmarks:q} {output:q} > {log:q} 2>&1"


# Synchronised calibrated views (config video.multiview): every person of each view
# (the estimator's --people), then one person triangulated across the views to SMPL-24
# (exoadapt.video.multiview), with a report of how well the views agreed.

# What reconstructing a recording needs, for the clip and its quick look alike.
MULTIVIEW_RECONSTRUCTION_INPUTS = {
    "people": lambda wildcards: [
        multiview_entry(wildcards).people_file(camera)
        for camera in multiview_entry(wildcards).cameras
    ],
    "calibration": lambda wildcards: multiview_entry(wildcards).calibration,
    "videos": lambda wildcards: multiview_entry(wildcards).videos,
}
MULTIVIEW_RECONSTRUCTION_PARAMS = {
    "cameras": lambda wildcards: list(multiview_entry(wildcards).cameras),
    "follow": lambda wildcards: multiview_entry(wildcards).follow,
    "follow_point": lambda wildcards: list(multiview_entry(wildcards).follow_point),
    "offsets": lambda wildcards: multiview_entry(wildcards).offsets_frames,
    "settings": config["video"]["multiview_settings"],
}


rule multiview_people:
    input:
        video=lambda wildcards: multiview_entry(wildcards).video(wildcards.camera),
    output:
        "results/video/multiview/{clip}/{camera}.people.npz",
    wildcard_constraints:
        clip="|".join(MULTIVIEW_CLIPS) or "no-multiview",
        camera="[A-Za-z0-9_-]+",
    params:
        python=str(POSE_PYTHON),
        src=str(REPO / "src"),
        estimator_code=ESTIMATOR_CODE_DIGEST,
    log:
        "results/logs/video/multiview/{clip}/{camera}.log",
    benchmark:
        "results/benchmarks/video/multiview/{clip}/{camera}.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    shell:
        "PYTHONPATH={params.src:q} {params.python:q} -m exoadapt.video.estimate "
        "{input.video:q} {output:q} --people > {log:q} 2>&1"


rule multiview_to_smpl:
    input:
        **MULTIVIEW_RECONSTRUCTION_INPUTS,
    output:
        clip="results/motion/multiview/{clip}.npz",
        report="results/video/multiview/{clip}/reconstruction.json",
    wildcard_constraints:
        clip="|".join(MULTIVIEW_CLIPS) or "no-multiview",
    params:
        **MULTIVIEW_RECONSTRUCTION_PARAMS,
        performer=lambda wildcards: multiview_entry(wildcards).performer,
        task=lambda wildcards: multiview_entry(wildcards).task,
        video_settings=VIDEO_SETTINGS.to_params(),
    log:
        "results/logs/video/multiview/{clip}/to_smpl.log",
    benchmark:
        "results/benchmarks/video/multiview/{clip}/to_smpl.tsv",
    priority: CRITICAL_PATH_PRIORITY
    threads: 1
    script:
        "../scripts/multiview_to_smpl.py"


# Each multi-view recording's clip, report and quick look (in `all`).
MULTIVIEW_OUTPUTS = [
    *[entry.output for entry in MULTIVIEW_CLIPS.values()],
    *[
        f"results/video/multiview/{clip}/{name}"
        for clip in MULTIVIEW_CLIPS
        for name in ("reconstruction.json", "contact_sheet.png", "elbow.png")
    ],
]


rule multiview:
    input:
        MULTIVIEW_OUTPUTS,


rule multiview_quicklook:
    input:
        **MULTIVIEW_RECONSTRUCTION_INPUTS,
    output:
        sheet=report(
            "results/video/multiview/{clip}/contact_sheet.png",
            caption="../report/multiview_contact_sheet.rst",
            category="Motion",
        ),
        elbow="results/video/multiview/{clip}/elbow.png",
    wildcard_constraints:
        clip="|".join(MULTIVIEW_CLIPS) or "no-multiview",
    params:
        **MULTIVIEW_RECONSTRUCTION_PARAMS,
    log:
        "results/logs/video/multiview/{clip}/quicklook.log",
    benchmark:
        "results/benchmarks/video/multiview/{clip}/quicklook.tsv",
    threads: 1
    script:
        "../scripts/multiview_quicklook.py"
