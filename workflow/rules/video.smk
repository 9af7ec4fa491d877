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
