"""Referring expressions for labelled views: candidates of each kind, every one run back as
a filter over the view's objects and kept only when it picks out exactly its target."""
