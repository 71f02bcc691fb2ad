"""The climbing task suite in the style of dm_control.suite: ``from tasks import suite``."""
