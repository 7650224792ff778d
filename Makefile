# orthoblend: `make demo` runs the main job on the embedded sample, `make test` runs every test.
# Both install what they need (the Rust build, a Python venv with the reference C3D readers).

CARGO ?= cargo
PYTHON ?= python3
VENV := tests/venv
BIN := target/release/orthoblend
DEMO := target/demo

.PHONY: all build demo test test-deps lint bench sample clean

all: build

build:
	$(CARGO) build --release --locked

demo: build
	@mkdir -p $(DEMO)
	$(BIN) inspect samples/take.c3d
	$(BIN) convert samples/take.c3d $(DEMO)/take_stabilized.trc --layout samples/layout.toml --stabilize
	$(BIN) convert $(DEMO)/take_stabilized.trc $(DEMO)/take_stabilized.csv
	$(BIN) analyze --mocap samples/take.c3d --layout samples/layout.toml
	@echo
	@echo "demo: the sample take with head motion removed is in $(DEMO)/take_stabilized.trc and .csv"
	@echo "demo: the blendshape model of the sample is reported above (orthoblend analyze)"
	@echo "demo: the sample itself (face.obj, layout.toml, take.c3d, take.trc, truth.bin) is in samples/"

$(VENV)/.installed: tests/requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --disable-pip-version-check -r tests/requirements.txt
	touch $@

test-deps: $(VENV)/.installed

lint:
	$(CARGO) fmt --check
	$(CARGO) clippy --all-targets --locked -- -D warnings

test: test-deps lint
	$(CARGO) test --locked

# Speed and memory figures for docs/performance.md (paper-scale takes, written to target/bench).
bench:
	$(CARGO) bench --locked --bench mocap
	$(CARGO) bench --locked --bench model
	$(CARGO) bench --locked --bench mesh
	$(CARGO) run --release --locked --example memory

# Regenerate the committed sample (tests check that samples/ is what this writes).
sample: build
	$(BIN) sample --out samples

clean:
	$(CARGO) clean
	rm -rf $(VENV)
