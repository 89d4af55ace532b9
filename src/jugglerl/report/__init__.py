"""``jugglerl report``: every experiment of the project, run or reused from a cache, in one HTML page
and a Markdown twin. registry: experiments and the plug-in hook; builtin: the project's experiments;
runner: config-hash cache and progress; render: HTML/Markdown; paper: the paper's numbers."""
