# backend module
