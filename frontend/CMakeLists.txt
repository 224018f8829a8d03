# frontend module
