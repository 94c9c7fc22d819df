"""`anglestate plan`: where to put the reflectors (issue 26; docs/plan.md)."""
