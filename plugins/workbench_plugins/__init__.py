"""First-party workbench plugins, each behind a protocol of the core package."""
