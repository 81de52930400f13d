"""`TransientThenRecord`: one scheme for the transient, another for the recorded window."""

from ._base import AbstractScheme


class TransientThenRecord(AbstractScheme):
    """The transient by `transient_scheme`, the recorded window by `record_scheme`
    (`contact="smooth_then_exact"`: smooth fixed RK4, then the exact law)."""

    transient_scheme: AbstractScheme
    record_scheme: AbstractScheme

    @property
    def contact(self):
        """The recorded window's contact law (what the diagnostics report)."""
        return self.record_scheme.contact

    def transient(self, coeffs, omega, y0, cfg):
        return self.transient_scheme.transient(coeffs, omega, y0, cfg)

    def record(self, coeffs, omega, y, stats, cfg):
        return self.record_scheme.record(coeffs, omega, y, stats, cfg)
