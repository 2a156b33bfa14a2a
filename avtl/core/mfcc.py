"""Mel-frequency cepstral coefficients for one audio frame, in numpy.

The paper classifies each 250 ms *audio frame* from its MFCC. Inside the audio frame the signal is cut into
short overlapping *windows* (STFT frames); each window gives one column of coefficients, and the columns are
summarised over the audio frame into one fixed-length feature vector.

Pipeline, per audio frame (the same steps and conventions as ``librosa.feature.mfcc``, so a test holds this
module to librosa):

1. Windows of ``win_length`` samples every ``hop_length`` samples, Hann window (periodic, centred in an
   ``n_fft`` buffer). ``center=False`` (default) keeps only windows that lie wholly inside the audio frame;
   ``center=True`` zero-pads ``n_fft // 2`` samples at both ends like librosa's default.
2. Power spectrum ``|rfft|**2``.
3. ``n_mels`` triangular mel filters between ``fmin`` and ``fmax`` (Slaney mel scale and area normalisation by
   default; ``htk=True`` for the HTK scale), as ``librosa.filters.mel``.
4. ``10 * log10(max(power, 1e-10))``, floored at ``top_db`` below the audio frame's maximum
   (``librosa.power_to_db`` with ``ref=1``).
5. Orthonormal DCT-II over the mel axis. The 0th coefficient (log energy, i.e. loudness) is left out by
   default, as in the paper: the ``n_mfcc`` features are c1..cN. With ``include_c0=True`` they are c0..c(N-1).
6. Optional deltas (``deltas=1``) and delta-deltas (``deltas=2``): Savitzky-Golay derivatives over
   ``delta_width`` windows, as ``librosa.feature.delta(mode="interp")`` (order 2 is fitted directly, as
   librosa does, not a delta of the delta).
7. Summary over the audio frame's windows: ``summary="mean"`` (default; 24 MFCC give the paper's 24
   features) or ``"mean+std"`` (twice as many features; the standard deviation keeps how much the sound
   changes inside the frame, which the mean of the deltas mostly loses).

Feature layout: ``[mean(c), mean(delta c), mean(delta2 c), std(c), std(delta c), std(delta2 c)]`` with the
blocks present according to ``deltas`` and ``summary``; each block has ``n_mfcc`` values.

Speed: all matrices (window, mel filterbank, DCT, delta operators) are built once per configuration in
:class:`MfccExtractor`; one 250 ms frame at 16 kHz is a handful of small matrix products.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, fields

import numpy as np

SUMMARIES = ("mean", "mean+std")


@dataclass(frozen=True)
class MfccConfig:
    """Parameters of the MFCC features (see the module docstring for what each step does).

    Defaults: 16 kHz, 24 coefficients without c0, 25 ms Hann windows every 10 ms in a 512-point FFT,
    40 Slaney mel filters over 50 Hz-8 kHz, dB floored 80 dB below the frame's peak, no deltas, mean summary.
    """

    sample_rate: int = 16000
    n_mfcc: int = 24
    include_c0: bool = False
    n_fft: int = 512
    win_length: int = 400
    hop_length: int = 160
    n_mels: int = 40
    fmin: float = 50.0
    fmax: float | None = None
    htk: bool = False
    center: bool = False
    top_db: float | None = 80.0
    deltas: int = 0
    delta_width: int = 9
    summary: str = "mean"

    def __post_init__(self) -> None:
        if self.n_mfcc < 1:
            raise ValueError(f"n_mfcc must be >= 1, got {self.n_mfcc}")
        if self.n_mfcc + (0 if self.include_c0 else 1) > self.n_mels:
            raise ValueError(
                f"n_mfcc={self.n_mfcc} (include_c0={self.include_c0}) needs more than n_mels={self.n_mels}"
            )
        if self.win_length > self.n_fft:
            raise ValueError(f"win_length {self.win_length} > n_fft {self.n_fft}")
        if self.deltas not in (0, 1, 2):
            raise ValueError(f"deltas must be 0, 1 or 2, got {self.deltas}")
        if self.summary not in SUMMARIES:
            raise ValueError(f"summary must be one of {SUMMARIES}, got {self.summary!r}")
        if self.delta_width < 3 or self.delta_width % 2 == 0:
            raise ValueError(f"delta_width must be odd and >= 3, got {self.delta_width}")
        if self.hop_length < 1 or self.sample_rate < 1:
            raise ValueError("hop_length and sample_rate must be positive")

    @property
    def fmax_hz(self) -> float:
        return float(self.fmax) if self.fmax is not None else self.sample_rate / 2.0

    @property
    def n_features(self) -> int:
        per_summary = self.n_mfcc * (1 + self.deltas)
        return per_summary * (2 if self.summary == "mean+std" else 1)

    def feature_names(self) -> list[str]:
        first = 0 if self.include_c0 else 1
        coeffs = [f"c{first + i}" for i in range(self.n_mfcc)]
        blocks = [coeffs]
        if self.deltas >= 1:
            blocks.append([f"d_{c}" for c in coeffs])
        if self.deltas == 2:
            blocks.append([f"dd_{c}" for c in coeffs])
        names = [f"mean_{n}" for block in blocks for n in block]
        if self.summary == "mean+std":
            names += [f"std_{n}" for block in blocks for n in block]
        return names

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> MfccConfig:
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known})

    def replace(self, **changes) -> MfccConfig:
        return MfccConfig.from_dict({**self.to_dict(), **changes})


# --- mel scale (librosa.core.convert.hz_to_mel / mel_to_hz) -------------------------------------------------


def hz_to_mel(hz: np.ndarray, htk: bool = False) -> np.ndarray:
    hz = np.asarray(hz, dtype=np.float64)
    if htk:
        return 2595.0 * np.log10(1.0 + hz / 700.0)
    f_sp = 200.0 / 3
    mels = hz / f_sp
    min_log_hz = 1000.0
    min_log_mel = min_log_hz / f_sp
    logstep = np.log(6.4) / 27.0
    return np.where(
        hz >= min_log_hz, min_log_mel + np.log(np.maximum(hz, 1e-12) / min_log_hz) / logstep, mels
    )


def mel_to_hz(mels: np.ndarray, htk: bool = False) -> np.ndarray:
    mels = np.asarray(mels, dtype=np.float64)
    if htk:
        return 700.0 * (10.0 ** (mels / 2595.0) - 1.0)
    f_sp = 200.0 / 3
    freqs = f_sp * mels
    min_log_hz = 1000.0
    min_log_mel = min_log_hz / f_sp
    logstep = np.log(6.4) / 27.0
    return np.where(mels >= min_log_mel, min_log_hz * np.exp(logstep * (mels - min_log_mel)), freqs)


def mel_filterbank(
    sample_rate: int, n_fft: int, n_mels: int, fmin: float, fmax: float, htk: bool = False
) -> np.ndarray:
    """``(n_mels, n_fft // 2 + 1)`` triangular filters, area-normalised ("slaney"), as librosa.filters.mel."""
    fft_freqs = np.fft.rfftfreq(n_fft, 1.0 / sample_rate)
    mel_points = np.linspace(hz_to_mel(fmin, htk), hz_to_mel(fmax, htk), n_mels + 2)
    hz_points = mel_to_hz(mel_points, htk)
    fdiff = np.diff(hz_points)
    ramps = hz_points[:, None] - fft_freqs[None, :]
    lower = -ramps[:-2] / fdiff[:-1, None]
    upper = ramps[2:] / fdiff[1:, None]
    weights = np.maximum(0.0, np.minimum(lower, upper))
    weights *= (2.0 / (hz_points[2 : n_mels + 2] - hz_points[:n_mels]))[:, None]
    return weights


def dct_matrix(n_out: int, n_in: int) -> np.ndarray:
    """First ``n_out`` rows of the orthonormal DCT-II of length ``n_in`` (scipy.fft.dct(norm="ortho"))."""
    k = np.arange(n_out)[:, None]
    n = np.arange(n_in)[None, :]
    m = np.cos(np.pi * k * (2 * n + 1) / (2.0 * n_in)) * np.sqrt(2.0 / n_in)
    m[0] /= np.sqrt(2.0)
    return m


def hann_window(n_fft: int, win_length: int) -> np.ndarray:
    """Periodic Hann of ``win_length`` centred in ``n_fft`` zeros (librosa's window + pad_center)."""
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(win_length) / win_length)
    out = np.zeros(n_fft)
    start = (n_fft - win_length) // 2
    out[start : start + win_length] = w
    return out


def savgol_operator(n_frames: int, width: int, order: int) -> np.ndarray:
    """``(n_frames, n_frames)`` matrix ``F`` such that ``F @ x`` is librosa.feature.delta(x, width, order).

    Savitzky-Golay filtering is linear, so filtering the identity gives its matrix; ``mode="interp"`` fits
    the edges to the first/last ``width`` points. When the audio frame has fewer windows than ``width``,
    the width shrinks to the largest odd number that fits (librosa would refuse).
    """
    from scipy.signal import savgol_filter

    width = min(width, n_frames if n_frames % 2 else n_frames - 1)
    if width <= order or width < 3:
        return np.zeros((n_frames, n_frames))
    return savgol_filter(np.eye(n_frames), width, deriv=order, polyorder=order, mode="interp", axis=0)


class MfccExtractor:
    """All matrices for one :class:`MfccConfig`, built once; see :meth:`features`, :meth:`features_batch`."""

    def __init__(self, config: MfccConfig):
        self.config = config
        c = config
        self.window = hann_window(c.n_fft, c.win_length).astype(np.float32)
        self.mel = mel_filterbank(c.sample_rate, c.n_fft, c.n_mels, c.fmin, c.fmax_hz, c.htk).astype(
            np.float32
        )
        first = 0 if c.include_c0 else 1
        self.dct = dct_matrix(first + c.n_mfcc, c.n_mels)[first:].astype(np.float32)
        # Mel and DCT folded into one product is not possible (the log sits between them), but their
        # transposes are stored contiguous for the row-major matmuls below.
        self.mel_t = np.ascontiguousarray(self.mel.T)
        # The FFT's complex output viewed as interleaved (re, im) floats: squaring it and multiplying by the
        # filter bank with every row repeated twice gives mel(|X|^2) in one product, without a |X|^2 array.
        self.mel_t_interleaved = np.ascontiguousarray(np.repeat(self.mel_t, 2, axis=0))
        self.dct_t = np.ascontiguousarray(self.dct.T)
        self._delta_ops: dict[int, tuple[np.ndarray, ...]] = {}

    def n_windows(self, n_samples: int) -> int:
        c = self.config
        if c.center:
            return 1 + n_samples // c.hop_length
        return 1 + max(0, n_samples - c.n_fft) // c.hop_length

    def _delta_operators(self, n_frames: int) -> tuple[np.ndarray, ...]:
        ops = self._delta_ops.get(n_frames)
        if ops is None:
            ops = tuple(
                np.ascontiguousarray(
                    savgol_operator(n_frames, self.config.delta_width, order).T.astype(np.float32)
                )
                for order in range(1, self.config.deltas + 1)
            )
            self._delta_ops[n_frames] = ops
        return ops

    def _framed(self, clips: np.ndarray) -> np.ndarray:
        """``(N, L)`` clips -> ``(N, T, n_fft)`` windows (views, no copy)."""
        c = self.config
        if c.center:
            pad = c.n_fft // 2
            clips = np.pad(clips, ((0, 0), (pad, pad)))
        if clips.shape[1] < c.n_fft:
            clips = np.pad(clips, ((0, 0), (0, c.n_fft - clips.shape[1])))
        n_frames = 1 + (clips.shape[1] - c.n_fft) // c.hop_length
        s0, s1 = clips.strides
        return np.lib.stride_tricks.as_strided(
            clips,
            shape=(clips.shape[0], n_frames, c.n_fft),
            strides=(s0, s1 * c.hop_length, s1),
            writeable=False,
        )

    def coefficients_batch(self, clips: np.ndarray) -> np.ndarray:
        """Per-window coefficients ``(N, T, n_mfcc)`` for ``(N, L)`` clips (no deltas, no summary)."""
        c = self.config
        clips = np.ascontiguousarray(clips, dtype=np.float32)
        frames = self._framed(clips) * self.window
        spec = _rfft(frames).view(np.float32)
        mel = (spec * spec) @ self.mel_t_interleaved
        db = 10.0 * np.log10(np.maximum(mel, 1e-10))
        if c.top_db is not None:
            floor = db.max(axis=(1, 2), keepdims=True) - np.float32(c.top_db)
            db = np.maximum(db, floor)
        return db @ self.dct_t

    def _summarise(self, coeffs: np.ndarray) -> np.ndarray:
        blocks = [coeffs]
        for op in self._delta_operators(coeffs.shape[1]):
            # op is F.T; windows run along axis 1: delta[n, t, k] = sum_s F[t, s] coeffs[n, s, k].
            blocks.append(np.einsum("st,nsk->ntk", op, coeffs, optimize=True))
        stacked = np.concatenate(blocks, axis=2)
        return _mean_std(stacked, axis=1, with_std=self.config.summary == "mean+std")

    def features_batch(self, clips: np.ndarray, max_windows_per_chunk: int = 32768) -> np.ndarray:
        """``(N, L)`` clips of one length -> ``(N, n_features)`` float32, in chunks to bound memory."""
        clips = np.asarray(clips, dtype=np.float32)
        if clips.ndim != 2:
            raise ValueError(f"features_batch expects (N, L) clips, got shape {clips.shape}")
        if len(clips) == 0:
            return np.zeros((0, self.config.n_features), np.float32)
        per_chunk = max(1, max_windows_per_chunk // max(1, self.n_windows(clips.shape[1])))
        parts = [
            self._summarise(self.coefficients_batch(clips[i : i + per_chunk]))
            for i in range(0, len(clips), per_chunk)
        ]
        return np.concatenate(parts, axis=0).astype(np.float32, copy=False)

    def features(self, samples: np.ndarray) -> np.ndarray:
        """One audio frame (1-D samples at ``config.sample_rate``) -> ``(n_features,)`` float32."""
        samples = np.asarray(samples, dtype=np.float32)
        if samples.ndim != 1:
            raise ValueError(f"features expects 1-D samples, got shape {samples.shape}")
        c = self.config
        x = samples
        if c.center:
            x = np.pad(x, c.n_fft // 2)
        if len(x) < c.n_fft:
            x = np.pad(x, (0, c.n_fft - len(x)))
        n_frames = 1 + (len(x) - c.n_fft) // c.hop_length
        frames = np.lib.stride_tricks.as_strided(
            x, shape=(n_frames, c.n_fft), strides=(x.strides[0] * c.hop_length, x.strides[0]), writeable=False
        )
        spec = _rfft(frames * self.window).view(np.float32)
        db = 10.0 * np.log10(np.maximum((spec * spec) @ self.mel_t_interleaved, 1e-10))
        if c.top_db is not None:
            np.maximum(db, db.max() - np.float32(c.top_db), out=db)
        coeffs = db @ self.dct_t
        blocks = [coeffs]
        for op in self._delta_operators(n_frames):
            blocks.append(op.T @ coeffs)
        stacked = blocks[0] if len(blocks) == 1 else np.concatenate(blocks, axis=1)
        return _mean_std(stacked, axis=0, with_std=c.summary == "mean+std").astype(np.float32, copy=False)


def _rfft(frames: np.ndarray) -> np.ndarray:
    """Real FFT over the last axis in single precision (scipy's pocketfft keeps float32 and is quicker than
    numpy's on these small batches)."""
    from scipy.fft import rfft

    return rfft(np.ascontiguousarray(frames, dtype=np.float32), axis=-1)


def _mean_std(x: np.ndarray, axis: int, with_std: bool) -> np.ndarray:
    """Mean (and population standard deviation) along ``axis``, concatenated; plain sums are several times
    quicker than np.mean/np.std on arrays this small."""
    inv_n = np.float32(1.0 / x.shape[axis])
    mean = x.sum(axis=axis) * inv_n
    if not with_std:
        return mean
    centred = x - np.expand_dims(mean, axis)
    std = np.sqrt((centred * centred).sum(axis=axis) * inv_n)
    return np.concatenate([mean, std], axis=-1)


@functools.lru_cache(maxsize=32)
def get_extractor(config: MfccConfig) -> MfccExtractor:
    """The cached extractor for ``config`` (configs are frozen, hence hashable)."""
    return MfccExtractor(config)


def mfcc_features(samples: np.ndarray, config: MfccConfig = MfccConfig()) -> np.ndarray:
    """Feature vector ``(config.n_features,)`` of one audio frame sampled at ``config.sample_rate``."""
    return get_extractor(config).features(samples)


def mfcc_features_batch(frames: np.ndarray, config: MfccConfig = MfccConfig()) -> np.ndarray:
    """Feature vectors ``(N, config.n_features)`` of ``(N, L)`` equal-length audio frames."""
    return get_extractor(config).features_batch(frames)


def mfcc_frames(samples: np.ndarray, config: MfccConfig = MfccConfig()) -> np.ndarray:
    """Per-window coefficients ``(n_mfcc, T)`` (librosa's layout) of one clip, before deltas and summary."""
    return get_extractor(config).coefficients_batch(np.asarray(samples, np.float32)[None])[0].T


def delta_frames(coefficients: np.ndarray, config: MfccConfig = MfccConfig(), order: int = 1) -> np.ndarray:
    """Delta (``order=1``) or delta-delta (``order=2``) of ``(n_mfcc, T)`` coefficients, as librosa's."""
    op = savgol_operator(coefficients.shape[1], config.delta_width, order)
    return (coefficients @ op.T).astype(np.float32)
