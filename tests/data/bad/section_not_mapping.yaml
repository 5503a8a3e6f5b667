# expect: tool
version: 1
tool: 5
