"""Tables as pandas frames, and their CSV and LaTeX renderings."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from exoadapt.catalogue.cohort import Cohort
from exoadapt.catalogue.tasks import TaskCatalogue
from exoadapt.io import atomic_write_text

_LATEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    # Text the tables write that plain LaTeX (without a Unicode font set-up) lacks.
    "±": r"$\pm$",
    "–": "--",
    "°": r"$^\circ$",
}

CATEGORY_LABELS = {"gesture": "gesture", "tai_chi": "Tai Chi", "object_handling": "object handling"}


def latex_escape(text: str) -> str:
    return "".join(_LATEX_SPECIAL.get(character, character) for character in text)


def _cell(value: object) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return latex_escape(str(value))


def latex_table(frame: pd.DataFrame, caption: str, label: str, align: str | None = None) -> str:
    """A booktabs table of ``frame`` (columns as headers, every cell escaped)."""
    align = align or "l" * len(frame.columns)
    header = " & ".join(latex_escape(str(column)) for column in frame.columns)
    rows = [" & ".join(_cell(value) for value in row) + r" \\" for row in frame.itertuples(False)]
    return "\n".join(
        [
            r"\begin{table}[t]",
            r"\centering",
            rf"\caption{{{latex_escape(caption)}}}",
            rf"\label{{{label}}}",
            rf"\begin{{tabular}}{{{align}}}",
            r"\toprule",
            header + r" \\",
            r"\midrule",
            *rows,
            r"\bottomrule",
            r"\end{tabular}",
            r"\end{table}",
            "",
        ]
    )


def task_table(catalogue: TaskCatalogue) -> pd.DataFrame:
    """One row per task: evaluation tasks first (paper order), then training tasks by category."""
    ordered = list(catalogue.evaluation_tasks) + sorted(
        catalogue.meta_training_tasks,
        key=lambda task: (list(CATEGORY_LABELS).index(task.category), task.id),
    )
    return pd.DataFrame(
        [
            {
                "task": task.id,
                "name": task.name,
                "category": CATEGORY_LABELS[task.category],
                "arms": task.arms,
                "load_kg": task.load.mass_kg,
                "role": task.role.replace("_", "-"),
                "evaluation_index": task.evaluation.index if task.evaluation else "",
                "novelty": task.evaluation.novelty if task.evaluation else "",
                "timing": task.template.timing,
                "repetition_s": task.template.duration_s,
            }
            for task in ordered
        ]
    )


def cohort_table(cohort: Cohort, roles: Sequence[str] = ("evaluation", "training")) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {
                "id": person.id,
                "role": person.role,
                "sex": person.sex,
                "age_years": person.age_years,
                "height_cm": round(person.height_m * 100, 1),
                "mass_kg": person.mass_kg,
                "handedness": person.handedness,
                "tempo": person.tempo,
                "amplitude": person.amplitude,
                "elbow_rom_deg": person.elbow_rom_deg,
            }
            for person in cohort
            if person.role in roles
        ]
    )


def write_table(
    frame: pd.DataFrame, csv_path: str | Path, tex_path: str | Path, caption: str, label: str
) -> None:
    atomic_write_text(csv_path, frame.to_csv(index=False))
    atomic_write_text(tex_path, latex_table(frame, caption, label))
