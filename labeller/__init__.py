"""Slip labels, windows, balancing, splits and dataset exports.

Labelling is pure functions over polars frames (`label_samples`, `annotate`, `label_trial`);
`export_dataset` streams trials through two passes into Parquet, .npy and .mat outputs with a
dataset card. See docs/architecture.md and docs/hardware.md §3-4 for the conventions reproduced.
"""

from labeller.annotate import (
    TrialConditions,
    annotate,
    attach_maneuver,
    direction_class,
    direction_kind_codes,
    speed_bin,
)
from labeller.augment import (
    AUGMENTATIONS,
    CHANNEL_MAPS,
    IMAGE_LAYOUT,
    VELOCITY_SIGNS,
    direction_class_map,
    flip_x,
    flip_y,
    rotate_180,
    to_image,
)
from labeller.balance import allocate, balance, select, trial_rng, undersample
from labeller.config import (
    SPLITS,
    Balance,
    ExportConfig,
    Format,
    Holdout,
    LabelConfig,
    NpyLayout,
    WindowConfig,
)
from labeller.errors import (
    DatasetExistsError,
    DatasetFileError,
    DatasetSplitError,
    FrameError,
    InvalidSamplesError,
    LabelConfigError,
    LabellerError,
    MarkedBadError,
    MixedRateError,
    UnusableTrialError,
)
from labeller.index import ProgressHook, TrialIndex
from labeller.kinematics import SensorKinematics, rotvec_to_matrix, sensor_kinematics
from labeller.label import SLIP_TYPES, STATUSES, label_samples, slip_type_codes
from labeller.pipeline import ExportResult, export_dataset
from labeller.rates import check_rates, measured_rate_hz
from labeller.resample import Resampled, resample
from labeller.samples import SAMPLE_COLUMNS, LabelledTrial, label_trial
from labeller.sources import (
    SET_ASIDE_DIRS,
    Found,
    LoadedTrial,
    discover,
    find_trials,
    load_trial,
    sha256_file,
)
from labeller.split import SplitItem, assign_splits
from labeller.summary import LabelSummary, slip_segments, stroke_table, summarize
from labeller.validity import INVALID_FIELDS, live_channels, non_finite
from labeller.windows import gather, segment_ids, segment_starts, window_ends
from labeller.windowview import WindowView, open_split

__all__ = [
    "AUGMENTATIONS",
    "CHANNEL_MAPS",
    "IMAGE_LAYOUT",
    "INVALID_FIELDS",
    "SAMPLE_COLUMNS",
    "SET_ASIDE_DIRS",
    "SLIP_TYPES",
    "SPLITS",
    "STATUSES",
    "VELOCITY_SIGNS",
    "Balance",
    "DatasetExistsError",
    "DatasetFileError",
    "DatasetSplitError",
    "ExportConfig",
    "ExportResult",
    "Format",
    "Found",
    "FrameError",
    "Holdout",
    "InvalidSamplesError",
    "LabelConfig",
    "LabelConfigError",
    "LabelSummary",
    "LabelledTrial",
    "LabellerError",
    "LoadedTrial",
    "MarkedBadError",
    "MixedRateError",
    "NpyLayout",
    "ProgressHook",
    "Resampled",
    "SensorKinematics",
    "SplitItem",
    "TrialConditions",
    "TrialIndex",
    "UnusableTrialError",
    "WindowConfig",
    "WindowView",
    "allocate",
    "annotate",
    "assign_splits",
    "attach_maneuver",
    "balance",
    "check_rates",
    "direction_class",
    "direction_class_map",
    "direction_kind_codes",
    "discover",
    "export_dataset",
    "find_trials",
    "flip_x",
    "flip_y",
    "gather",
    "label_samples",
    "label_trial",
    "live_channels",
    "load_trial",
    "measured_rate_hz",
    "non_finite",
    "open_split",
    "resample",
    "rotate_180",
    "rotvec_to_matrix",
    "segment_ids",
    "segment_starts",
    "select",
    "sensor_kinematics",
    "sha256_file",
    "slip_segments",
    "slip_type_codes",
    "speed_bin",
    "stroke_table",
    "summarize",
    "to_image",
    "trial_rng",
    "undersample",
    "window_ends",
]
