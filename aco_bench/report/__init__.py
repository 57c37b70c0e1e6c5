"""Reports from the results store (``aco-bench report``) and the nightly regression (``aco-bench nightly``)."""

from aco_bench.report.build import ReportRequest, build_report
from aco_bench.report.data import RunSummary, load_runs, parse_filters

__all__ = ["ReportRequest", "RunSummary", "build_report", "load_runs", "parse_filters"]
