"""The paper's own study: the controller comparison (Table 2), its reproduction report, the demo."""
