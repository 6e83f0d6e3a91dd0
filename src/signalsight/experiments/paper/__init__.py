"""The paper's reproduction: its groups and tables, experiments 1 and 2, the Greenshields
calibration, the reports and the results page."""
