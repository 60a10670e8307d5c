"""Row/column command-grid speller: grid, flash schedule, score accumulation.

The seed's interface (seed 001) is a 4x4 grid of robot commands whose rows and columns
flash in random order: 100 ms flash, 100 ms dark, at least 600 ms between two flashes of
the same row or column, a few repetitions per selection. The attended cell is the one
whose row and column collect the largest summed classifier scores (Farwell & Donchin,
EEG Clin. Neurophysiol. 70, 1988).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._validation import check_int, is_real
from ..errors import ValidationError

__all__ = ["ROBOT_COMMANDS", "BCI2000_LETTERS", "CommandGrid", "FlashSchedule",
           "SpellerDecoder"]

#: The seed's 4x4 grid of robot commands, row by row.
ROBOT_COMMANDS: tuple[tuple[str, ...], ...] = (
    ("@LEFT", "@FWRD", "@RGHT", "#HELLO"),
    ("@TRNL", "@BACK", "@TRHT", "#GBYE"),
    ("PAUSE", "CPOSE", "RESUM", "#HWRU"),
    ("*WAVE", "*CLAP", "*SHAKE", "#FINE"),
)
#: The BCI2000 P3Speller 6x6 matrix (A-Z, 1-9, ?), row by row.
BCI2000_LETTERS: tuple[tuple[str, ...], ...] = tuple(
    tuple("ABCDEFGHIJKLMNOPQRSTUVWXYZ123456789?"[6 * r: 6 * r + 6]) for r in range(6))


class CommandGrid:
    """An R x C grid of labelled cells; stimulus codes 1..R are rows, R+1..R+C columns.

    The code numbering is BCI2000's ``StimulusCode`` convention.

    Parameters
    ----------
    labels : sequence of sequences of str, optional
        Rows of labels; default :data:`ROBOT_COMMANDS`.
    """

    def __init__(self, labels: Sequence[Sequence[str]] | None = None):
        rows = ROBOT_COMMANDS if labels is None else labels
        if isinstance(rows, str) or len(rows) == 0:
            raise ValidationError("labels", "a non-empty sequence of rows of labels", rows)
        rows = [list(r) if not isinstance(r, str) else [r] for r in rows]
        n_cols = len(rows[0])
        for i, r in enumerate(rows):
            if len(r) != n_cols or n_cols == 0:
                raise ValidationError("labels", f"rows of equal, non-zero length {n_cols}",
                                      f"row {i} has {len(r)} labels")
            for j, lab in enumerate(r):
                if not isinstance(lab, str) or not lab.strip():
                    raise ValidationError("labels", "non-empty string labels",
                                          f"{lab!r} at row {i}, column {j}")
        flat = [lab for r in rows for lab in r]
        if len(set(flat)) != len(flat):
            dup = sorted({lab for lab in flat if flat.count(lab) > 1})
            raise ValidationError("labels", "unique labels", f"duplicates {dup}")
        self._rows = tuple(tuple(r) for r in rows)
        self._index = {lab: (i, j) for i, r in enumerate(rows) for j, lab in enumerate(r)}

    @classmethod
    def from_flat(cls, labels: Sequence[str], n_rows: int, n_cols: int) -> CommandGrid:
        """Build from row-major ``labels`` (e.g. BCI2000 ``TargetDefinitions``)."""
        if len(labels) != n_rows * n_cols:
            raise ValidationError("labels", f"{n_rows} x {n_cols} = {n_rows * n_cols} labels",
                                  len(labels))
        return cls([list(labels[r * n_cols:(r + 1) * n_cols]) for r in range(n_rows)])

    @property
    def n_rows(self) -> int:
        return len(self._rows)

    @property
    def n_cols(self) -> int:
        return len(self._rows[0])

    @property
    def labels(self) -> tuple[tuple[str, ...], ...]:
        return self._rows

    @property
    def n_codes(self) -> int:
        return self.n_rows + self.n_cols

    def label(self, row: int, col: int) -> str:
        """Label of the cell at ``row``, ``col`` (0-based)."""
        return self._rows[row][col]

    def position(self, label: str) -> tuple[int, int]:
        """(row, column) of ``label``, 0-based."""
        try:
            return self._index[label]
        except KeyError:
            raise ValidationError("label", "a label of the grid", label) from None

    def codes_of(self, label: str) -> tuple[int, int]:
        """Stimulus codes (row code, column code) that flash ``label``."""
        r, c = self.position(label)
        return r + 1, self.n_rows + c + 1

    def cells_of_code(self, code: int) -> list[tuple[int, int]]:
        """Cells flashed by stimulus ``code``."""
        if not 1 <= code <= self.n_codes:
            raise ValidationError("code", f"a stimulus code in 1..{self.n_codes}", code)
        if code <= self.n_rows:
            return [(code - 1, j) for j in range(self.n_cols)]
        return [(i, code - self.n_rows - 1) for i in range(self.n_rows)]

    @property
    def informative_codes(self) -> list[int]:
        """Codes worth flashing: rows when there are >= 2 rows, columns when >= 2."""
        return _informative_codes(self)

    def __repr__(self) -> str:
        return f"CommandGrid({self.n_rows}x{self.n_cols})"


def _informative_codes(grid: CommandGrid) -> list[int]:
    """Codes worth flashing: rows when there are >= 2 rows, columns when >= 2 columns."""
    codes = list(range(1, grid.n_rows + 1)) if grid.n_rows > 1 else []
    if grid.n_cols > 1:
        codes += list(range(grid.n_rows + 1, grid.n_codes + 1))
    return codes


class FlashSchedule:
    """Random row/column flash order with a minimum gap between flashes of one item.

    Each repetition flashes every row and every column once (a row or column that spans
    the whole grid carries no information and is not flashed, e.g. the single column of
    an R x 1 grid). Flash ``k`` starts at ``k * (flash_duration + isi)``; consecutive
    flashes of the same item are at least ``min_gap`` seconds apart (onset to onset),
    also across repetition boundaries.

    Parameters
    ----------
    grid : CommandGrid
    n_repetitions : int
    flash_duration, isi : float
        Seconds (seed: 0.1 and 0.1).
    min_gap : float
        Seconds between two flashes of the same item (seed: 0.6).
    random_state : int, numpy Generator or None

    Attributes
    ----------
    codes : ndarray of int, shape (n_flashes,)
    onsets : ndarray of float, shape (n_flashes,)
        Seconds from the start of the selection.
    repetition : ndarray of int, shape (n_flashes,)
    """

    def __init__(self, grid: CommandGrid | None = None, n_repetitions: int = 3,
                 flash_duration: float = 0.1, isi: float = 0.1, min_gap: float = 0.6,
                 random_state=None):
        grid = CommandGrid() if grid is None else grid
        if not isinstance(grid, CommandGrid):
            raise ValidationError("grid", "a CommandGrid", type(grid).__name__)
        check_int(n_repetitions, "n_repetitions")
        for name, v in (("flash_duration", flash_duration), ("isi", isi)):
            if not (is_real(v) and v > 0):
                raise ValidationError(name, "a positive duration in seconds", v)
        if not (is_real(min_gap) and min_gap >= 0):
            raise ValidationError("min_gap", "a non-negative duration in seconds", min_gap)
        self.grid = grid
        self.n_repetitions = int(n_repetitions)
        self.flash_duration = float(flash_duration)
        self.isi = float(isi)
        self.min_gap = float(min_gap)
        self.soa = self.flash_duration + self.isi
        items = _informative_codes(grid)
        if not items:
            raise ValidationError("grid", "at least 2 cells to choose between", repr(grid))
        self.items = np.array(items, dtype=np.int64)
        # flashes of one item are at best len(items) slots apart (same order every time)
        gap_slots = int(np.ceil(self.min_gap / self.soa - 1e-9))
        if len(items) < gap_slots:
            raise ValidationError(
                "min_gap", f"at most {len(items)} flashes x {self.soa:g} s = "
                f"{len(items) * self.soa:g} s for the {len(items)} rows/columns of a "
                f"{grid.n_rows}x{grid.n_cols} grid", self.min_gap)
        self._gap_slots = gap_slots
        rng = np.random.default_rng(random_state)
        self.codes = self._draw(rng)
        n = self.codes.size
        self.onsets = np.arange(n) * self.soa
        self.repetition = np.repeat(np.arange(self.n_repetitions), len(items))

    def _draw(self, rng) -> np.ndarray:
        order: list[int] = []
        last: dict[int, int] = {}
        for _ in range(self.n_repetitions):
            for _attempt in range(50):
                rep = self._one_repetition(rng, last, len(order))
                if rep is not None:
                    break
            else:  # repeating the previous order always meets the gap (checked above)
                rep = order[-len(self.items):]
            for k, code in enumerate(rep):
                last[code] = len(order) + k
            order += rep
        return np.array(order, dtype=np.int64)

    def _one_repetition(self, rng, last, start):
        remaining = list(self.items.tolist())
        rep = []
        for slot in range(start, start + len(remaining)):
            ok = [c for c in remaining if slot - last.get(c, -10**9) >= self._gap_slots]
            if not ok:
                return None
            pick = ok[int(rng.integers(len(ok)))]
            rep.append(pick)
            remaining.remove(pick)
        return rep

    def __len__(self) -> int:
        return int(self.codes.size)


class SpellerDecoder:
    """Accumulate per-flash classifier scores and pick the attended cell.

    With classifier outputs :math:`s_k` that act as log-likelihood ratios (logistic
    regression decision values, LDA scores), the posterior of cell :math:`(r, c)` after
    the flashes so far is

    .. math:: P(r, c) \\propto \\exp\\bigl(\\beta \\sum_{k:\\,\\mathrm{code}_k \\in
              \\{r, c\\}} s_k\\bigr),

    (independent flashes, uniform prior). The selection is the argmax; its posterior is
    the confidence.

    Parameters
    ----------
    grid : CommandGrid
    beta : float
        Score scale (1 for calibrated log-odds).
    threshold : float or None
        Dynamic stopping: :meth:`should_stop` becomes True once the best cell's posterior
        reaches this value, checked after complete repetitions only.
    min_repetitions : int
        Never stop before this many complete repetitions.
    """

    def __init__(self, grid: CommandGrid | None = None, beta: float = 1.0,
                 threshold: float | None = None, min_repetitions: int = 1):
        self.grid = CommandGrid() if grid is None else grid
        if not (is_real(beta) and beta > 0):
            raise ValidationError("beta", "a positive scale", beta)
        if threshold is not None and not (0 < threshold <= 1):
            raise ValidationError("threshold", "None or a probability in (0, 1]", threshold)
        self.beta = float(beta)
        self.threshold = threshold
        self.min_repetitions = int(min_repetitions)
        self.reset()

    def reset(self) -> None:
        """Forget all scores (start a new selection)."""
        self.sums = np.zeros(self.grid.n_codes + 1)
        self.counts = np.zeros(self.grid.n_codes + 1, dtype=np.int64)

    def update(self, codes, scores) -> None:
        """Add the scores of flashes with stimulus ``codes`` (scalars or arrays)."""
        codes = np.atleast_1d(np.asarray(codes))
        scores = np.atleast_1d(np.asarray(scores, dtype=np.float64))
        if codes.shape != scores.shape:
            raise ValidationError("scores", f"one score per code, shape {codes.shape}",
                                  scores.shape)
        if not np.isfinite(scores).all():
            raise ValidationError("scores", "finite values (no NaN or inf)", "NaN/inf")
        if codes.size and (codes.min() < 1 or codes.max() > self.grid.n_codes
                           or not np.all(np.equal(np.mod(codes, 1), 0))):
            raise ValidationError("codes", f"stimulus codes in 1..{self.grid.n_codes}",
                                  codes[:5].tolist())
        np.add.at(self.sums, codes.astype(np.int64), scores)
        np.add.at(self.counts, codes.astype(np.int64), 1)

    def cell_scores(self) -> np.ndarray:
        """Summed row + column score of every cell, shape (n_rows, n_cols)."""
        R = self.grid.n_rows
        return self.sums[1:R + 1][:, None] + self.sums[R + 1:][None, :]

    def posterior(self) -> np.ndarray:
        """Posterior probability of every cell, shape (n_rows, n_cols)."""
        z = self.beta * self.cell_scores()
        z = np.exp(z - z.max())
        return z / z.sum()

    def select(self) -> tuple[str, float]:
        """(label, confidence) of the most likely cell."""
        if self.counts.sum() == 0:
            raise ValidationError("scores", "at least one flash before select()", 0)
        post = self.posterior()
        r, c = np.unravel_index(int(np.argmax(post)), post.shape)
        return self.grid.label(int(r), int(c)), float(post[r, c])

    @property
    def n_repetitions(self) -> int:
        """Complete repetitions so far (every informative code flashed that often)."""
        return int(self.counts[_informative_codes(self.grid)].min())

    def should_stop(self) -> bool:
        """Dynamic stopping: True once the best posterior reaches ``threshold``."""
        if self.threshold is None:
            return False
        reps = self.n_repetitions
        if reps < max(1, self.min_repetitions):
            return False
        if not np.all(self.counts[1:][self.counts[1:] > 0] == reps):
            return False  # only judge after complete repetitions
        return float(self.posterior().max()) >= self.threshold
