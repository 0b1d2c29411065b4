"""TDCP factors of the graph estimators: :mod:`fgnlos.factors.tdcp` (re-exported)."""

from fgnlos.factors.tdcp import TdcpRows, TdcpSource, slip_params, tdcp_clock_key

__all__ = ["TdcpRows", "TdcpSource", "slip_params", "tdcp_clock_key"]
