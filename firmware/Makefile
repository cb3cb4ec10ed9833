# The project's firmware, built with Debian's gcc-arm-none-eabi (apt-get install
# gcc-arm-none-eabi libnewlib-arm-none-eabi). The ELFs go to build/, never committed.
CC := arm-none-eabi-gcc
# the Python with cantools, which generates the gateway's DBC code: the checkout's venv if it has one
PYTHON ?= $(firstword $(wildcard ../.venv/bin/python) python3)
CFLAGS := -mcpu=cortex-m3 -mthumb -Os -g -Wall -Wextra -Werror -ffreestanding -ffunction-sections -Icommon
LDFLAGS := -nostartfiles -Tcommon/lpc1768.ld -Wl,--gc-sections -specs=nano.specs -specs=nosys.specs
BUILD := build

ELFS := $(BUILD)/battery_monitor.elf $(BUILD)/gateway.elf $(BUILD)/irq_timing.elf $(BUILD)/spin.elf $(BUILD)/fault.elf \
	$(BUILD)/emac_echo.elf

.PHONY: all clean
all: $(ELFS)

$(BUILD)/battery_monitor.elf: battery_monitor/battery_monitor.c common/startup.c common/uart0.c common/uart0.h \
		common/lpc17xx.h common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ battery_monitor/battery_monitor.c common/startup.c common/uart0.c

# The gateway's pack/unpack code is generated from the DBC at build time, never committed.
# cantools encodes in Python with round(), half to even; the C code's round() is half away
# from zero, so it is built with rint(), which rounds half to even in the default mode.
DBC := ../nodes/contract/axebot.dbc
GEN := $(BUILD)/generated
GATEWAY_SRC := $(wildcard gateway/*.c) common/startup.c common/uart0.c

$(GEN)/axebot.c $(GEN)/axebot.h &: $(DBC)
	@mkdir -p $(GEN)
	@$(PYTHON) -c "import cantools" 2>/dev/null || { echo "firmware: $(PYTHON) has no cantools (pip install cantools, or make PYTHON=<a python with it>)"; exit 1; }
	$(PYTHON) -m cantools generate_c_source --use-round -o $(GEN) $(DBC)

$(BUILD)/gateway.elf: $(GATEWAY_SRC) $(wildcard gateway/*.h) $(GEN)/axebot.c $(GEN)/axebot.h common/uart0.h \
		common/lpc17xx.h common/lpc1768.ld
	$(CC) $(CFLAGS) -Igateway -I$(GEN) -Dround=rint $(LDFLAGS) -o $@ $(GATEWAY_SRC) $(GEN)/axebot.c -lm

$(BUILD)/irq_timing.elf: tests/irq_timing.S common/startup.c common/lpc17xx.h common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ tests/irq_timing.S common/startup.c

$(BUILD)/spin.elf: tests/spin.S common/startup.c common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ tests/spin.S common/startup.c

$(BUILD)/fault.elf: tests/fault.S common/startup.c common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ tests/fault.S common/startup.c

$(BUILD)/emac_echo.elf: tests/emac_echo.c common/startup.c common/lpc17xx.h common/lpc1768.ld
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ tests/emac_echo.c common/startup.c

clean:
	rm -rf $(BUILD)
