"""``python -m policies.lm --data D --tokenizer T --out R [...]``: ``haoi train lm``'s flags, the
entry point ``torchrun --nproc_per_node N -m policies.lm ...`` launches on every rank."""

from policies.lm.trainer import main

raise SystemExit(main())
