# proto module
