# orthoblend: `make demo` runs the main job on the embedded sample, `make test` runs every test.
# Both install what they need (the Rust build, a Python venv with the reference C3D readers, the
# npm glTF clients, and Debian's Blender when run as root).

CARGO ?= cargo
PYTHON ?= python3
VENV := tests/venv
BIN := target/release/orthoblend
DEMO := target/demo

.PHONY: all build demo test test-deps blender lint bench sample clean

all: build

build:
	$(CARGO) build --release --locked

demo: build
	@mkdir -p $(DEMO)
	$(BIN) inspect samples/take.c3d
	$(BIN) convert samples/take.c3d $(DEMO)/take_stabilized.trc --layout samples/layout.toml --stabilize
	$(BIN) convert $(DEMO)/take_stabilized.trc $(DEMO)/take_stabilized.csv
	$(BIN) analyze --mocap samples/take.c3d --layout samples/layout.toml
	$(BIN) build --mocap samples/take.c3d --mesh samples/face.obj --layout samples/layout.toml -o samples/face.glb --report $(DEMO)/build.json
	@echo
	@echo "demo: the sample take with head motion removed is in $(DEMO)/take_stabilized.trc and .csv"
	@echo "demo: the blendshape model of the sample is reported above (orthoblend analyze)"
	@echo "demo: samples/face.glb is the asset: 30 orthogonal morph targets playing the take (animation 'take');"
	@echo "demo:   open it in Blender (File > Import > glTF 2.0) or any glTF viewer; the build report is $(DEMO)/build.json"
	@echo "demo: the sample itself (face.obj, layout.toml, take.c3d, take.trc, truth.bin) is in samples/"

$(VENV)/.installed: tests/requirements.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --disable-pip-version-check -r tests/requirements.txt
	touch $@

tests/clients/node_modules/.installed: tests/clients/package.json tests/clients/package-lock.json
	cd tests/clients && npm ci --no-audit --no-fund --loglevel=error
	touch $@

# Blender for the import-edit-export round trip: Debian's package, installed when missing and
# make runs as root (otherwise the Blender tests print a notice and skip).
blender:
	@if command -v blender >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing Blender and python3-numpy (Debian packages) for the round-trip tests"; \
		(apt-get update -qq || true) && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends blender python3-numpy >/dev/null; \
	else echo "notice: blender is not installed and make is not root; the Blender round trip will be skipped"; fi

test-deps: $(VENV)/.installed tests/clients/node_modules/.installed blender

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
	$(CARGO) bench --locked --bench build
	$(CARGO) bench --locked --bench roundtrip
	$(CARGO) run --release --locked --example memory

# Regenerate the committed sample (tests check that samples/ is what this writes).
sample: build
	$(BIN) sample --out samples

clean:
	$(CARGO) clean
	rm -rf $(VENV) tests/clients/node_modules
