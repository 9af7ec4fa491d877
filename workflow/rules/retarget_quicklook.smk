# Quick-look of the retargeting for the clips of config retarget.quicklook: the model beside
# the source keypoints (GIF, MuJoCo off-screen rendering) and the elbow angle against the
# clip's ground truth where it has one (PNG).

from exoadapt.retarget.quicklook_clips import quicklook_clips

try:
    RETARGET_QUICKLOOK = quicklook_clips(
        config["retarget"]["quicklook"],
        {(SYNTHETIC_SOURCE, name) for name in SYNTHETIC.all_clip_names()} | set(REAL_RECORDINGS),
        _config_sources(),
    )
except InputError as failure:
    raise WorkflowError(str(failure)) from None

RETARGET_QUICKLOOK_OUTPUTS = [path for entry in RETARGET_QUICKLOOK for path in entry.outputs]


rule retarget_quicklook:
    input:
        clip="results/motion/{source}/{clip}.npz",
        npz="results/retarget/{source}/{clip}.npz",
        table="results/retarget/{source}/{clip}.parquet",
    output:
        gif=report(
            "results/retarget/quicklook/{source}/{clip}.gif",
            caption="../report/retarget_quicklook.rst",
            category="Retargeting",
        ),
        plot=report(
            "results/retarget/quicklook/{source}/{clip}_elbow.png",
            caption="../report/retarget_quicklook_elbow.rst",
            category="Retargeting",
        ),
    wildcard_constraints:
        source="|".join(MOTION_SOURCES),
    params:
        max_frames=90,  # pictures in the GIF; longer clips play faster (the GIF says how much)
        gif_fps=15,
        panel_px=320,
        dpi=config["figures"]["dpi"],
    log:
        "results/logs/retarget/quicklook/{source}/{clip}.log",
    benchmark:
        "results/benchmarks/retarget/quicklook/{source}/{clip}.tsv",
    threads: 1
    script:
        "../scripts/retarget_quicklook.py"
