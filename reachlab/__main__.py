from reachlab.cli import main

raise SystemExit(main())
